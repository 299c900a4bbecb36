"""Map loaders: every format read as documented, every malformed case named by file and line/field."""

from __future__ import annotations

import numpy as np
import pytest

from planner import GridMap, MapFormatError


def _write(path, text, newline="\n"):
    path.write_bytes(text.replace("\n", newline).encode())
    return path


MOVINGAI = "type octile\nheight 3\nwidth 4\nmap\n.@..\nGST.\n..W.\n"


@pytest.mark.parametrize("newline", ["\n", "\r\n"])
def test_movingai_rows_are_line_indices(tmp_path, newline):
    g = GridMap.load(_write(tmp_path / "m.map", MOVINGAI, newline))
    assert (g.width, g.height) == (4, 3)
    want = np.array([[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 0]], dtype=bool)
    assert np.array_equal(g.occupied, want)
    assert not g.is_free(1, 0) and g.is_free(0, 1)  # (x, y) = (col, line index)


@pytest.mark.parametrize("text, where", [
    ("type octile\nheight x\nwidth 4\nmap\n....\n", "'height'"),
    ("type octile\nwidth 4\nmap\n....\n", "'height' is missing"),
    ("type octile\nheight 2\nwidth 4\nmap\n....\n...\n", "line 6"),
    ("type octile\nheight 3\nwidth 4\nmap\n....\n....\n", "line 7"),
    ("type octile\nheight 1\nwidth 4\nbogus line\nmap\n....\n", "line 4"),
    ("type octile\nheight 1\nwidth 4\n", "no 'map' line"),
])
def test_movingai_malformed_names_file_and_line(tmp_path, text, where):
    path = _write(tmp_path / "bad.map", text)
    with pytest.raises(MapFormatError) as info:
        GridMap.load(path)
    assert str(path) in str(info.value) and where in str(info.value)


def test_ascii_grid(tmp_path):
    g = GridMap.load(_write(tmp_path / "a.txt", "..#\n@..\n\n"))
    assert np.array_equal(g.occupied, [[False, False, True], [True, False, False]])
    with pytest.raises(MapFormatError, match=r"b\.txt.*line 2.*'x'"):
        GridMap.load(_write(tmp_path / "b.txt", "...\n.x.\n"))
    with pytest.raises(MapFormatError, match=r"c\.txt.*line 2"):
        GridMap.load(_write(tmp_path / "c.txt", "...\n..\n"))


def _pgm(path, pixels, magic="P5"):
    h, w = pixels.shape
    if magic == "P5":
        path.write_bytes(f"P5\n# made by a test\n{w} {h}\n255\n".encode()
                         + pixels.astype(np.uint8).tobytes())
    else:
        body = "\n".join(" ".join(str(int(v)) for v in row) for row in pixels)
        path.write_text(f"P2\n{w} {h}\n255\n{body}\n")
    return path


# image row 0 (north): black (occupied), grey 205 (unknown), white (free)
IMAGE = np.array([[0, 254, 254], [205, 254, 254], [254, 254, 0]])


@pytest.mark.parametrize("magic", ["P5", "P2"])
def test_ros_map_flips_rows_and_honours_thresholds(tmp_path, magic):
    _pgm(tmp_path / "site.pgm", IMAGE, magic)
    yaml = _write(tmp_path / "site.yaml",
                  "image: site.pgm\nresolution: 0.05\norigin: [-1.0, 2.0, 0.0]\n"
                  "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196  # comment\n")
    g = GridMap.load(yaml)
    assert g.resolution == 0.05 and g.origin == (-1.0, 2.0)
    # grid row 0 = image's last row (south)
    assert np.array_equal(g.occupied, [[False, False, True], [True, False, False],
                                       [True, False, False]])
    assert np.array_equal(g.unknown, [[False] * 3, [True, False, False], [False] * 3])
    free_unknown = GridMap.load(yaml, unknown="free")
    assert not free_unknown.occupied[1, 0] and free_unknown.unknown[1, 0]
    assert free_unknown.occupied[2, 0]


def test_ros_negate(tmp_path):
    _pgm(tmp_path / "n.pgm", np.array([[255, 0]]))
    g = GridMap.load(_write(tmp_path / "n.yaml", "image: n.pgm\nresolution: 1\nnegate: 1\n"))
    assert np.array_equal(g.occupied, [[True, False]])  # negated: white = occupied


@pytest.mark.parametrize("yaml, where", [
    ("image: s.pgm\n", "'resolution' is missing"),
    ("image: s.pgm\nresolution: fast\n", "line 2: field 'resolution'"),
    ("image: s.pgm\nresolution: 1\nnegate: maybe\n", "line 3: field 'negate'"),
    ("image: missing.pgm\nresolution: 1\n", "line 1: field 'image'"),
    ("resolution: 1\n", "'image' is missing"),
    ("image s.pgm\n", "line 1"),
])
def test_ros_malformed_names_file_and_field(tmp_path, yaml, where):
    _pgm(tmp_path / "s.pgm", IMAGE)
    path = _write(tmp_path / "bad.yaml", yaml)
    with pytest.raises(MapFormatError) as info:
        GridMap.load(path)
    assert str(path) in str(info.value) and where in str(info.value)


def test_ros_bad_pgm_is_named(tmp_path):
    (tmp_path / "x.pgm").write_bytes(b"P6\n2 2\n255\n" + bytes(12))
    with pytest.raises(MapFormatError, match=r"x\.pgm.*P5 or P2"):
        GridMap.load(_write(tmp_path / "x.yaml", "image: x.pgm\nresolution: 1\n"))
    (tmp_path / "y.pgm").write_bytes(b"P5\n4 4\n255\n" + bytes(3))
    with pytest.raises(MapFormatError, match=r"y\.pgm.*truncated"):
        GridMap.load(_write(tmp_path / "y.yaml", "image: y.pgm\nresolution: 1\n"))


WORLD = """
[world]
size_m = [5.0, 4.0]
resolution_m = 0.5
[home]
lat_deg = -35.0
lon_deg = 149.0
alt_m = 584.0
[rover]
x_m = 0.5
y_m = 0.5
[[obstacle]]
kind = "circle"
x_m = 1.25
y_m = 1.25
radius_m = 0.3
[[obstacle]]
kind = "box"
x_m = 4.0
y_m = 3.0
width_m = 1.0
height_m = 0.5
[[mover]]
x_m = 2.0
y_m = 2.0
radius_m = 0.3
vx_mps = 0.1
vy_mps = 0.0
"""


def test_world_toml_rasterises_static_obstacles(tmp_path):
    g = GridMap.load(_write(tmp_path / "w.toml", WORLD))
    assert (g.width, g.height, g.resolution) == (10, 8, 0.5)
    want = np.zeros((8, 10), dtype=bool)
    want[2, 2] = True               # circle: only the cell centred on (1.25, 1.25)
    want[5:7, 7:9] = True           # box x 3.5..4.5, y 2.75..3.25: centres 3.75, 4.25 x 2.75, 3.25
    assert np.array_equal(g.occupied, want)  # the mover is ignored


def test_world_toml_lays_a_grid_map_at_the_origin(tmp_path):
    _write(tmp_path / "grid.txt", "#..\n...\n")  # 3x2 cells of 1 m; row 0 = line 0
    text = WORLD.replace("resolution_m = 0.5", 'resolution_m = 0.5\nmap = "grid.txt"')
    g = GridMap.load(_write(tmp_path / "w.toml", text))
    # grid cell (0, 0) covers x, y in [0, 1): world cells (0..1, 0..1) at 0.5 m
    assert g.occupied[0:2, 0:2].all() and not g.occupied[0:2, 2:4].any()


@pytest.mark.parametrize("edit, where", [
    (("[rover]", "[rover]\nwheels = 4"), "'rover.wheels'"),
    (("[home]", "[garden]\nx = 1\n[home]"), "'garden'"),
    (('kind = "box"', 'kind = "cone"'), "'obstacle[1].kind'"),
    (("radius_m = 0.3\n[[obstacle]]", "radius_m = -1\n[[obstacle]]"), "'obstacle[0].radius_m'"),
    (("size_m = [5.0, 4.0]", "size_m = [5.0]"), "'world.size_m'"),
    (("resolution_m = 0.5", "resolution_m = 'fine'"), "'world.resolution_m'"),
    (("[world]", "[world\n"), "w.toml"),
])
def test_world_toml_errors_name_the_key(tmp_path, edit, where):
    path = _write(tmp_path / "w.toml", WORLD.replace(*edit, 1))
    with pytest.raises(MapFormatError) as info:
        GridMap.load(path)
    assert str(path) in str(info.value) and where in str(info.value)


def test_missing_and_unsupported_files(tmp_path):
    with pytest.raises(FileNotFoundError):
        GridMap.load(tmp_path / "nope.map")
    with pytest.raises(MapFormatError, match="unsupported"):
        GridMap.load(_write(tmp_path / "x.png", "x"))
    with pytest.raises(ValueError):
        GridMap.load(_write(tmp_path / "ok.txt", "."), unknown="maybe")


def test_ros_raw_mode_reads_percentages(tmp_path):
    _pgm(tmp_path / "r.pgm", np.array([[0, 100, 50, 255]]))
    g = GridMap.load(_write(tmp_path / "r.yaml", "image: r.pgm\nresolution: 1\nmode: raw\n"))
    assert np.array_equal(g.occupied, [[False, True, True, True]])  # 50 % and >100 unknown
    assert np.array_equal(g.unknown, [[False, False, True, True]])
