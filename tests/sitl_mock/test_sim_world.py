"""World files: strict parsing, bundled worlds, grid files, geometry and random movers."""

import math

import numpy as np
import pytest
from scipy import ndimage

from sitl_mock.world import Box, StaticWorld, WorldError, list_worlds, load_world, parse_world, \
    place_random_movers

MINIMAL = """
[world]
size_m = [10.0, 8.0]
resolution_m = 0.5
[home]
lat_deg = -35.0
lon_deg = 149.0
[rover]
x_m = 1.0
y_m = 1.0
"""


def test_bundled_worlds_are_there_and_follow_the_shipping_rules():
    names = list_worlds()
    for required in ("paper-fig14", "paper-dynamic-20", "corridor", "maze", "open-field",
                     "unreachable"):
        assert required in names
    for name in names:
        w = load_world(name)
        assert w.goal is not None and w.goal.tolerance_m == 0.75, name
        assert w.rover.radius_m == 0.3, name


def _connected(name: str, margin_m: float) -> bool:
    """Is the goal reachable by a disc of rover radius + margin through the static raster?"""
    w = load_world(name)
    s = StaticWorld(w)
    free = ~s.raster
    grow = int(math.ceil((w.rover.radius_m + margin_m) / w.resolution_m - 0.5))
    if grow > 0:
        yy, xx = np.mgrid[-grow:grow + 1, -grow:grow + 1]
        free = ~ndimage.binary_dilation(s.raster, structure=xx ** 2 + yy ** 2 <= grow ** 2)
        free[:grow, :] = free[-grow:, :] = False
        free[:, :grow] = free[:, -grow:] = False
    labels, _n = ndimage.label(free)
    cell = lambda x, y: (int(y / w.resolution_m), int(x / w.resolution_m))  # noqa: E731
    a, b = labels[cell(w.rover.x_m, w.rover.y_m)], labels[cell(w.goal.x_m, w.goal.y_m)]
    return a != 0 and a == b


@pytest.mark.parametrize("name", [n for n in list_worlds() if not n.startswith("unreachable")])
def test_goal_reachable_with_the_clearance_budget(name):
    assert _connected(name, margin_m=0.2), f"{name}: goal not reachable by an inflated rover"


@pytest.mark.parametrize("name", [n for n in list_worlds() if n.startswith("unreachable")])
def test_unreachable_worlds_have_no_route(name):
    assert not _connected(name, margin_m=0.0)


def test_paper_fig14_gaps_pass_the_clearance_budget():
    w = load_world("paper-fig14")
    assert (w.goal.x_m, w.goal.y_m) == (17.0, 18.0)
    discs = [o for o in w.obstacles if not isinstance(o, Box)]
    corners = {(o.x_m, o.y_m) for o in discs}
    assert {(16, 19), (16, 17), (18, 17), (18, 19)} <= corners
    ring = [o for o in discs if (o.x_m, o.y_m) in {(16, 19), (16, 17), (18, 17), (18, 19)}]
    for a in ring:
        for b in ring:
            d = math.hypot(a.x_m - b.x_m, a.y_m - b.y_m)
            if 0 < d < 2.5:   # neighbours on the square's sides
                assert d - a.radius_m - b.radius_m >= 2 * w.rover.radius_m + 0.5


def test_unknown_keys_are_errors_naming_the_key():
    with pytest.raises(WorldError, match="'colour'"):
        parse_world(MINIMAL + "colour = 'red'\n")
    with pytest.raises(WorldError, match="'speed' in \\[rover\\]"):
        parse_world(MINIMAL.replace("y_m = 1.0", "y_m = 1.0\nspeed = 3"))
    with pytest.raises(WorldError, match="'height' in \\[obstacle 0\\]"):
        parse_world(MINIMAL + '[[obstacle]]\nkind = "box"\nx_m = 1\ny_m = 1\nwidth_m = 1\n'
                              'height_m = 1\nheight = 2\n')
    with pytest.raises(WorldError, match="missing table \\[home\\]"):
        parse_world(MINIMAL.replace("[home]\nlat_deg = -35.0\nlon_deg = 149.0\n", ""))
    with pytest.raises(WorldError, match="'kind'"):
        parse_world(MINIMAL + '[[obstacle]]\nkind = "star"\n')
    with pytest.raises(WorldError, match="unknown world"):
        load_world("no-such-world")


def test_defaults_and_optional_tables():
    w = parse_world(MINIMAL)
    assert w.rover.radius_m == 0.3 and w.rover.max_speed_mps == 2.0 and w.goal is None
    assert w.movers == () and w.random_movers is None and w.fence_m == ()
    assert load_world("fenced").fence_m[0] == (1.0, 1.0)


def test_raster_and_signed_distance_of_shapes():
    text = MINIMAL + ('[[obstacle]]\nkind = "box"\nx_m = 5.0\ny_m = 4.0\nwidth_m = 2.0\nheight_m = 1.0\n'
                      '[[obstacle]]\nkind = "circle"\nx_m = 2.0\ny_m = 6.0\nradius_m = 0.5\n')
    s = StaticWorld(parse_world(text))
    assert s.raster.shape == (16, 20)
    # box covers x 4..6, y 3.5..4.5 -> the cells whose centres lie inside: cols 8..11, rows 7..8
    assert s.raster[7:9, 8:12].all() and not s.raster[7:9, 7].any() and not s.raster[6, 8:12].any()
    d, n = s.signed_distance(np.array([[5.0, 6.0], [5.0, 4.0], [2.0, 7.0], [0.2, 3.0]]))
    assert d[0] == pytest.approx(1.5) and tuple(n[0]) == pytest.approx((0, 1))
    assert d[1] == pytest.approx(-0.5)                 # inside the box
    assert d[2] == pytest.approx(0.5)                  # above the circle
    assert d[3] == pytest.approx(0.2) and tuple(n[3]) == pytest.approx((1, 0))   # west border
    fd, _ = s.field_distance(np.array([[5.0, 6.0], [2.0, 7.0]]))
    assert fd == pytest.approx([1.5, 0.5], abs=0.02)


def test_movingai_grid_file_laid_at_the_origin(tmp_path):
    # 1 m cells, line 0 at y = 0 (row = line, as the .scen files and planner's loader take it)
    (tmp_path / "g.map").write_text("type octile\nheight 3\nwidth 4\nmap\n@...\n....\n...@\n")
    (tmp_path / "w.toml").write_text(MINIMAL.replace("size_m = [10.0, 8.0]", "size_m = [4.0, 3.0]")
                                     .replace("[world]", '[world]\nmap = "g.map"')
                                     .replace("x_m = 1.0\ny_m = 1.0", "x_m = 2.0\ny_m = 1.5"))
    s = StaticWorld(load_world(tmp_path / "w.toml"))
    assert s.raster.shape == (6, 8)                 # 0.5 m raster of the 1 m cells
    expected = np.zeros((3, 4), bool)
    expected[0, 0] = expected[2, 3] = True
    assert np.array_equal(s.raster[::2, ::2], expected) and np.array_equal(s.raster[1::2, 1::2], expected)
    d, _ = s.signed_distance(np.array([[2.0, 1.5]]))
    assert d[0] == pytest.approx(math.hypot(3.0 - 2.0, 2.0 - 1.5), abs=1e-9)  # cell (3, 2) at x 3..4


def test_ros_yaml_pgm_grid(tmp_path):
    img = np.full((2, 4), 254, np.uint8)
    img[0, 1] = 0      # occupied, north row
    img[1, 3] = 205    # unknown -> blocked
    (tmp_path / "m.pgm").write_bytes(b"P5\n4 2\n255\n" + img.tobytes())
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 1.0\norigin: [1.0, 0, 0]\n"
                                     "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    (tmp_path / "w.toml").write_text(MINIMAL.replace("size_m = [10.0, 8.0]", "size_m = [5.0, 2.0]")
                                     .replace("resolution_m = 0.5", 'resolution_m = 1.0\nmap = "m.yaml"')
                                     .replace("y_m = 1.0", "y_m = 0.5"))
    s = StaticWorld(load_world(tmp_path / "w.toml"))
    # the map's origin is honoured: its column 0 starts at x = 1 m
    assert s.raster.tolist() == [[False, False, False, False, True],
                                 [False, False, True, False, False]]


def test_missing_map_file_is_named(tmp_path):
    (tmp_path / "w.toml").write_text(MINIMAL.replace("[world]", '[world]\nmap = "nope.map"'))
    with pytest.raises(WorldError, match="nope.map"):
        load_world(tmp_path / "w.toml")


def test_random_movers_are_seeded_and_placed_clear():
    w = load_world("paper-dynamic-20")
    s = StaticWorld(w)
    avoid = [(w.rover.x_m, w.rover.y_m), (w.goal.x_m, w.goal.y_m)]
    a = place_random_movers(s, w.random_movers, avoid, [])
    b = place_random_movers(s, w.random_movers, avoid, [])
    c = place_random_movers(s, w.random_movers, avoid, [], seed=99)
    assert a == b and a != c and len(a) == 20
    for m in a:
        assert min(math.hypot(m.x_m - x, m.y_m - y) for x, y in avoid) >= 1.5
        assert s.is_free_disc(m.x_m, m.y_m, m.radius_m)
        assert math.hypot(m.vx_mps, m.vy_mps) == pytest.approx(0.3)
    for i, m in enumerate(a):
        for n in a[i + 1:]:
            assert math.hypot(m.x_m - n.x_m, m.y_m - n.y_m) >= m.radius_m + n.radius_m


@pytest.mark.parametrize("name", list_worlds())
def test_the_mock_rasters_each_world_as_gridmap_load_does(name):
    from planner import GridMap

    g = GridMap.load(load_world(name).source)
    s = StaticWorld(load_world(name))
    assert g.occupied.shape == s.raster.shape and g.resolution == s.resolution_m
    assert np.array_equal(g.occupied, s.raster)
