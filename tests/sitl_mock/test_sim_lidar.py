"""The simulated lidar against hand-placed geometry (ranges in cm, sectors clockwise from the nose)."""

import math

import numpy as np
import pytest

from sitl_mock.lidar import MAX_CM, NO_DATA, NOTHING_CM, SECTORS, Lidar, sector_of_bearing
from sitl_mock.world import StaticWorld, parse_world

HEADER = """
[world]
size_m = [{sx}, {sy}]
resolution_m = 0.25
[home]
lat_deg = -35.0
lon_deg = 149.0
[rover]
x_m = 1.0
y_m = 1.0
"""


def lidar_for(extra: str = "", sx=20.0, sy=20.0):
    spec = parse_world(HEADER.format(sx=sx, sy=sy) + extra)
    s = StaticWorld(spec)
    return Lidar(s.raster, s.resolution_m, s.size_m)


def test_border_ranges_in_each_direction_facing_east():
    raw = lidar_for().sectors_cm(10.0, 6.0, 0.0)
    assert len(raw) == SECTORS and raw.dtype == np.uint16
    cm = raw.astype(int)
    assert cm[0] == pytest.approx(1000, abs=1)     # nose: east border 10 m away
    assert cm[18] == pytest.approx(600, abs=1)     # 90 deg clockwise = south: y = 0 is 6 m away
    assert cm[36] == pytest.approx(1000, abs=1)    # tail: west
    assert cm[54] == pytest.approx(1200, abs=1) or cm[54] == NOTHING_CM   # north: 14 m


def test_heading_rotates_the_sectors():
    cm = lidar_for().sectors_cm(10.0, 6.0, math.pi / 2).astype(int)   # facing north
    assert cm[0] == NOTHING_CM                              # 14 m to the north border
    assert cm[18] == pytest.approx(1000, abs=1)             # clockwise 90 = east


def test_nothing_in_range_reads_max_plus_one():
    cm = lidar_for(sx=40.0, sy=40.0).sectors_cm(20.0, 20.0, 0.3)
    assert (cm == MAX_CM + 1).all()


def test_box_range_within_one_cell():
    box = '[[obstacle]]\nkind = "box"\nx_m = 9.0\ny_m = 5.0\nwidth_m = 2.0\nheight_m = 4.0\n'
    cm = lidar_for(box).sectors_cm(5.0, 5.0, 0.0)
    assert abs(int(cm[0]) - 300) <= 25      # the box's west face is at x = 8
    # a box south-east of the rover shows up clockwise of the nose, not counter-clockwise
    box2 = '[[obstacle]]\nkind = "box"\nx_m = 7.0\ny_m = 3.0\nwidth_m = 1.0\nheight_m = 1.0\n'
    cm2 = lidar_for(box2).sectors_cm(5.0, 5.0, 0.0)
    bearing = sector_of_bearing(45.0)
    assert cm2[bearing] < 300 and cm2[SECTORS - bearing] > 500


def test_circle_and_mover_ranges():
    circle = '[[obstacle]]\nkind = "circle"\nx_m = 5.0\ny_m = 9.0\nradius_m = 1.0\n'
    lidar = lidar_for(circle)
    cm = lidar.sectors_cm(5.0, 5.0, math.pi / 2)
    assert abs(int(cm[0]) - 300) <= 25
    movers = np.array([[8.0, 5.0, 0.5]])
    cm = lidar.sectors_cm(5.0, 5.0, 0.0, movers).astype(int)
    assert cm[0] == pytest.approx(250, abs=2)          # movers are exact discs


def test_dropout_marks_sectors_as_no_data():
    lidar = lidar_for()
    rng = np.random.default_rng(1)
    assert (lidar.sectors_cm(10, 10, 0, dropout=1.0, rng=rng) == NO_DATA).all()
    assert not (lidar.sectors_cm(10, 10, 0, dropout=0.0, rng=rng) == NO_DATA).any()
    half = lidar.sectors_cm(10, 10, 0, dropout=0.5, rng=rng)
    assert 10 < int((half == NO_DATA).sum()) < 62


def test_sector_of_bearing():
    assert sector_of_bearing(0.0) == 0
    assert sector_of_bearing(2.4) == 0
    assert sector_of_bearing(2.6) == 1
    assert sector_of_bearing(-2.6) == 71
    assert sector_of_bearing(90.0) == 18
