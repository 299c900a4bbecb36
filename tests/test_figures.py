"""`rover-planner figures --out DIR` writes every listed PNG."""

from rover_planner.cli import main
from rover_planner.figures import FIGURES

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_figures_writes_every_png(tmp_path, capsys):
    out = tmp_path / "figs"
    assert main(["figures", "--out", str(out)]) == 0
    expected = {"fig02", "fig10", "fig11", "fig13", "fig14_15", "fig17", "fig18"}
    assert set(FIGURES) == expected
    for stem in expected:
        png = out / f"{stem}.png"
        assert png.is_file(), stem
        data = png.read_bytes()
        assert data[:8] == PNG_MAGIC, stem
        assert len(data) > 20_000, (stem, len(data))  # a drawn figure, not an empty canvas
    printed = capsys.readouterr().out.split()
    assert sorted(printed) == sorted(str(out / f"{s}.png") for s in expected)


def test_figures_refuses_a_file_as_out_dir(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["figures", "--out", str(f)]) == 2
    assert "not a directory" in capsys.readouterr().err
