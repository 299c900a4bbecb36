"""Collisions, clearance, bouncing movers and AUTO mission execution, without any wire."""

import math

import pytest

from sitl_mock.autopilot import AUTO, GUIDED, HOLD, Autopilot
from sitl_mock.geodesy import Home, enu_to_int
from sitl_mock.mission import MISSION, MissionItem, MissionStore, home_item
from sitl_mock.physics import Command, RoverLimits, RoverState
from sitl_mock.scene import Scene
from sitl_mock.world import MoverSpec, StaticWorld, parse_world

WORLD = """
[world]
size_m = [20.0, 10.0]
resolution_m = 0.25
[home]
lat_deg = -35.0
lon_deg = 149.0
[rover]
x_m = 2.0
y_m = 5.0
[[obstacle]]
kind = "box"
x_m = 10.0
y_m = 5.0
width_m = 1.0
height_m = 4.0
"""
LIM = RoverLimits()
HOME = Home(-35.0, 149.0, 0.0)


def make_scene(movers=(), x=2.0, y=5.0, yaw=0.0):
    static = StaticWorld(parse_world(WORLD))
    return Scene(static, RoverState(x, y, yaw), 0.3, list(movers), goal_xy=(18.0, 5.0))


def test_driving_into_a_wall_counts_one_collision_and_negative_clearance():
    sc = make_scene()
    for _ in range(600):
        sc.step(Command(1.0, 0.0), 0.02, LIM)
    assert sc.collisions == 1
    assert sc.min_clearance_m < 0
    assert sc.rover.x_m < 9.5 - 0.3 + 0.11            # stopped at the wall, not through it
    assert sc.path_length_m == pytest.approx(sc.rover.x_m - 2.0, abs=1e-6)


def test_clearance_while_moving_past_the_wall():
    sc = make_scene(y=1.0 + 0.3 + 0.5)    # the box spans y 3..7; drive along y = 1.8 (border 1.8 away)
    for _ in range(500):
        sc.step(Command(1.0, 0.0), 0.02, LIM)
    assert sc.collisions == 0
    # nearest: the box's bottom face at y = 3 -> 3 - 1.8 - 0.3 = 0.9; the border at y = 0 -> 1.5
    assert sc.min_clearance_m == pytest.approx(0.9, abs=1e-6)


def test_a_parked_rover_is_never_hit_and_movers_bounce_off_it():
    mover = MoverSpec(5.0, 5.0, 0.3, -0.5, 0.0)   # heading straight at the rover
    sc = make_scene([mover])
    signs = []
    for _ in range(1000):
        sc.step(Command(0.0, 0.0), 0.02, LIM)
        if not signs or math.copysign(1, sc.mover_vel[0, 0]) != signs[-1]:
            signs.append(math.copysign(1, sc.mover_vel[0, 0]))
        assert math.hypot(sc.mover_pos[0, 0] - 2.0, sc.mover_pos[0, 1] - 5.0) >= 0.6
    assert sc.mover_contacts == 0 and sc.collisions == 0
    assert signs[:3] == [-1, 1, -1]     # off the rover, off the wall, back again


def test_movers_stay_inside_the_border_and_out_of_obstacles():
    movers = [MoverSpec(3.0 + k, 2.0 + 0.5 * (k % 3), 0.3, 0.7 * math.cos(k), 0.7 * math.sin(k))
              for k in range(5)]
    sc = make_scene(movers, x=18.0, y=9.0)
    for _ in range(1500):
        sc.step(Command(0.0, 0.0), 0.02, LIM)
        d, _ = sc.static.signed_distance(sc.mover_pos)
        assert (d > sc.mover_r - 0.05).all()


def test_driving_into_a_mover_is_a_collision_and_a_contact():
    mover = MoverSpec(5.0, 5.0, 0.3, 0.0, 0.0)   # standing still in the rover's way
    sc = make_scene([mover])
    for _ in range(300):
        sc.step(Command(1.0, 0.0), 0.02, LIM)
    assert sc.mover_contacts >= 1 and sc.collisions >= 1


def _store(points):
    lat, lon = enu_to_int(0, 0, HOME)
    store = MissionStore(home_item(lat, lon, 0.0))
    items = [home_item(lat, lon, 0.0)]
    for k, (x, y) in enumerate(points, start=1):
        la, lo = enu_to_int(x, y, HOME)
        items.append(MissionItem(k, 6, 16, x=la, y=lo))
    store.replace(MISSION, items)
    return store


def _fly(ap, sc, seconds):
    reached = []
    for k in range(int(seconds / 0.02)):
        sc.step(ap.command(sc.rover), 0.02, ap.limits())
        ap.after_step(sc.rover, k * 0.02)
        reached += [e.seq for e in ap.events if e.kind == "reached"]
        ap.events.clear()
    return reached


def test_auto_flies_the_mission_reports_each_item_and_holds_at_the_end():
    store = _store([(4.0, 2.0), (6.0, 1.5), (8.0, 1.0), (14.0, 1.0), (16.0, 6.0)])
    ap = Autopilot(store, HOME, 2.0)
    sc = make_scene()
    assert ap.set_mode(AUTO, sc.rover)[0]
    assert _fly(ap, sc, 5.0) == []                   # disarmed: nothing moves
    assert sc.path_length_m == 0
    ap.arm(True)
    reached = _fly(ap, sc, 60.0)
    assert reached == [1, 2, 3, 4, 5]
    assert ap.mode == HOLD and ap.mission_complete
    assert math.hypot(sc.rover.x_m - 16.0, sc.rover.y_m - 6.0) <= 0.3 + 0.05
    assert sc.rover.speed_mps == 0.0


def test_auto_needs_a_mission_and_an_upload_in_auto_continues_from_the_current_index():
    lat, lon = enu_to_int(0, 0, HOME)
    empty = MissionStore(home_item(lat, lon, 0.0))
    ap = Autopilot(empty, HOME, 2.0)
    rover = RoverState(2, 5, 0)
    assert ap.set_mode(AUTO, rover) == (False, "no mission")
    store = _store([(4, 5), (5, 5), (6, 5), (7, 5)])
    ap = Autopilot(store, HOME, 2.0)
    ap.set_mode(AUTO, rover)
    ap.set_current(3, rover)
    new = _store([(3, 9), (4, 9)])
    store.replace(MISSION, new.items(MISSION))
    ap.mission_replaced(rover)
    assert ap.mode == AUTO and ap.current_seq == 2   # 3 clamped to the new last item


def test_guided_goes_to_the_target_and_waits():
    ap = Autopilot(_store([(5, 5)]), HOME, 2.0)
    sc = make_scene()
    ap.arm(True)
    assert not ap.set_guided_target(4, 8, sc.rover)     # not in GUIDED
    ap.set_mode(GUIDED, sc.rover)
    assert ap.set_guided_target(4.0, 8.0, sc.rover)
    _fly(ap, sc, 20)
    assert ap.mode == GUIDED and ap.target_reached
    assert math.hypot(sc.rover.x_m - 4.0, sc.rover.y_m - 8.0) <= 0.35
