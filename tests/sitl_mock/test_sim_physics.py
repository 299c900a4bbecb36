"""The pure rover model and the waypoint follower (no wire, no processes)."""

import math

import pytest

from sitl_mock.physics import Command, NavParams, RoverLimits, RoverState, follow_segment, step, \
    waypoint_reached

LIM = RoverLimits(max_speed_mps=2.0, accel_mps2=1.0, decel_mps2=2.0,
                  max_turn_rate_rps=math.radians(90))


def run(state, command, seconds, dt=0.02, limits=LIM):
    for _ in range(int(round(seconds / dt))):
        state = step(state, command, dt, limits)
    return state


def test_acceleration_is_limited():
    s = run(RoverState(0, 0, 0), Command(2.0, 0), 0.5)
    assert s.speed_mps == pytest.approx(0.5, abs=1e-9)
    assert s.x_m == pytest.approx(0.5 * 1.0 * 0.5 ** 2, abs=1e-6)   # x = a t^2 / 2
    assert s.y_m == pytest.approx(0.0, abs=1e-12)


def test_speed_is_capped_and_never_negative():
    assert run(RoverState(0, 0, 0), Command(9.0, 0), 5).speed_mps == pytest.approx(2.0)
    assert run(RoverState(0, 0, 0, 1.0), Command(-3.0, 0), 2).speed_mps == 0.0


def test_turn_rate_is_capped_and_heading_moves_counter_clockwise():
    s = run(RoverState(0, 0, 0), Command(0.0, 10.0), 0.5,
            limits=RoverLimits(max_turn_rate_rps=math.radians(90), turn_accel_rps2=1e6))
    assert s.yaw_rate_rps == pytest.approx(math.radians(90))
    # the first step averages the old (0) and new rate: 90 deg/s over 0.5 s less half a step
    assert s.yaw_rad == pytest.approx(math.radians(90) * (0.5 - 0.01), abs=1e-6)


def test_moves_along_its_heading():
    s = run(RoverState(0, 0, math.pi / 2, 1.0), Command(1.0, 0), 1.0)
    assert s.x_m == pytest.approx(0.0, abs=1e-9)
    assert s.y_m == pytest.approx(1.0, abs=1e-9)


def test_braking_distance_matches_the_model():
    s0 = RoverState(0, 0, 0, 2.0)
    s = run(s0, Command(0.0, 0), 3.0)
    assert s.speed_mps == 0.0
    assert s.x_m == pytest.approx(LIM.braking_distance_m(2.0), abs=0.03)   # v^2 / 2a = 1 m


def test_waypoint_reached_within_radius_or_once_passed():
    start, wp = (0.0, 0.0), (5.0, 0.0)
    assert waypoint_reached(RoverState(4.8, 0.1, 0), start, wp, 0.3)
    assert not waypoint_reached(RoverState(4.0, 0.0, 0), start, wp, 0.3)
    assert waypoint_reached(RoverState(5.2, 1.0, 0), start, wp, 0.3)    # passed the line


def test_pure_pursuit_reaches_a_waypoint_behind_and_aside():
    s = RoverState(0, 0, math.pi)          # facing away from the target
    nav = NavParams(wp_radius_m=0.3, cruise_speed_mps=1.5)
    wp = (6.0, 4.0)
    for k in range(3000):
        s = step(s, follow_segment(s, (0, 0), wp, nav, LIM, end_speed_mps=0.0), 0.02, LIM)
        if math.hypot(s.x_m - wp[0], s.y_m - wp[1]) <= 0.3:
            break
    else:
        pytest.fail(f"never reached {wp}; ended at {s}")
    assert k * 0.02 < 15.0


def test_follow_segment_slows_for_a_stop():
    far = follow_segment(RoverState(0, 0, 0, 1.0), (0, 0), (10, 0), NavParams(cruise_speed_mps=2),
                         LIM, end_speed_mps=0.0)
    near = follow_segment(RoverState(9.9, 0, 0, 1.0), (0, 0), (10, 0),
                          NavParams(cruise_speed_mps=2), LIM, end_speed_mps=0.0)
    assert far.speed_mps == pytest.approx(2.0)
    assert near.speed_mps < 0.7
