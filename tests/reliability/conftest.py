"""Fixtures of the reliability tests."""

import pytest

from rel_geometry import wall_map_text


@pytest.fixture
def wall_map(tmp_path):
    """Path of the walled MovingAI map (see `rel_geometry.WALL_BOX_M`)."""
    p = tmp_path / "wall.map"
    p.write_text(wall_map_text())
    return p
