"""The mover guard's decisions on hand-made tracks (ENU metres, autopilot seconds)."""

from __future__ import annotations

from companion import mover_guard
from companion.mover_guard import MoverGuard
from companion.telemetry import Pose
from companion.world_model import Track


def _guard(**kw) -> MoverGuard:
    args = dict(horizon_s=1.5, stop_m=0.25, clear_s=0.5, rover_radius_m=0.3, min_hits=3,
                min_speed_mps=0.15)
    args.update(kw)
    return MoverGuard(**args)


ROVER = Pose(x_m=0.0, y_m=0.0, yaw_rad=0.0, vx_mps=0.0, vy_mps=0.0, stamp_s=0.0)


def test_a_mover_heading_at_the_rover_stops_it_and_one_leaving_does_not():
    g = _guard()
    # 2 m east, coming west at 1 m/s: centres meet in 1.5 s at the horizon's end, gap
    # = 2 - 1.5 - 0.2 - 0.3 = 0.0 m < 0.25
    coming = Track(x_m=2.0, y_m=0.0, r_m=0.2, vx_mps=-1.0, hits=5, moved_in=2)
    hold, threat = g.check([coming], [coming], ROVER, 10.0, holding=False)
    assert hold and threat.track is coming
    assert abs(threat.gap_m - 0.0) < 1e-9 and abs(threat.in_s - 1.5) < 1e-9
    leaving = Track(x_m=2.0, y_m=0.0, r_m=0.2, vx_mps=1.0, hits=5, moved_in=2)
    assert _guard().check([leaving], [leaving], ROVER, 10.0, holding=False) == (False, None)
    # the same approach slower: 0.5 m/s closes only 0.75 m in the horizon, gap 0.75 m
    slow = Track(x_m=2.0, y_m=0.0, r_m=0.2, vx_mps=-0.5, hits=5, moved_in=2)
    assert _guard().check([slow], [slow], ROVER, 10.0, holding=False) == (False, None)
    far = Track(x_m=mover_guard.RANGE_M + 1.0, y_m=0.0, r_m=0.2, vx_mps=-20.0, hits=5,
                moved_in=2)
    assert _guard().check([far], [far], ROVER, 10.0, holding=False) == (False, None)


def test_a_hold_lasts_clear_s_after_the_last_threat():
    g = _guard(clear_s=0.5)
    coming = Track(x_m=1.0, y_m=0.0, r_m=0.2, vx_mps=-1.0, hits=5, moved_in=2)
    assert g.check([coming], [coming], ROVER, 10.0, holding=False)[0]
    gone = Track(x_m=5.0, y_m=5.0, r_m=0.2, vx_mps=1.0, hits=5, moved_in=2)
    assert g.check([gone], [gone], ROVER, 10.1, holding=True) == (True, None)
    assert g.check([gone], [gone], ROVER, 10.4, holding=True) == (True, None)
    assert g.check([gone], [gone], ROVER, 10.7, holding=True) == (False, None)


def test_an_unconfirmed_moving_track_counts_only_when_near():
    g = _guard()
    near = Track(x_m=1.0, y_m=0.0, r_m=0.2, vx_mps=-0.5, hits=3, moved_in=1)
    assert g.check([near], [], ROVER, 1.0, holding=False)[0]
    never_moved = Track(x_m=1.0, y_m=0.0, r_m=0.2, vx_mps=-0.5, hits=3, moved_in=0)
    assert _guard().check([never_moved], [], ROVER, 1.0, holding=False) == (False, None)


def test_a_track_that_holds_without_going_anywhere_is_let_go_until_it_moves():
    g = _guard()
    # a jittering "mover" overlapping the rover's edge: gap < 0, so it holds
    post = Track(x_m=0.45, y_m=0.0, r_m=0.2, vx_mps=-0.2, hits=9, moved_in=1)
    t0 = 100.0
    assert g.check([post], [post], ROVER, t0, holding=False)[0]
    steps = int(mover_guard.MAX_HOLD_S / 0.1)
    for k in range(1, steps):   # held up to MAX_HOLD_S
        assert g.check([post], [post], ROVER, t0 + 0.1 * k, holding=True)[0]
    t = t0 + mover_guard.MAX_HOLD_S + 0.2
    assert g.check([post], [post], ROVER, t, holding=True) == (False, None)   # let go
    post.x_m += 0.3   # jitter within STAY_M: still ignored
    assert g.check([post], [post], ROVER, t + 1.0, holding=False) == (False, None)
    # it moves away and comes back fast: a real mover, guarded again
    post.x_m, post.vx_mps = 2.0, -1.0
    hold, threat = g.check([post], [post], ROVER, t + 3.0, holding=False)
    assert hold and threat.track is post
    assert g.ignored == {}   # guarded again: off the ignored list


def test_a_slow_mover_that_holds_the_rover_is_not_let_go():
    g = _guard()
    # 0.2 m/s straight at the rover, already close: it creeps 0.4 m in, then stands
    slow = Track(x_m=0.95, y_m=0.0, r_m=0.2, vx_mps=-0.2, hits=9, moved_in=3)
    t0 = 50.0
    for k in range(0, 80):   # 8 s of cycles, the track creeping in (and then standing)
        slow.x_m = max(0.95 - 0.02 * k, 0.55)
        hold, _ = g.check([slow], [slow], ROVER, t0 + 0.1 * k, holding=k > 0)
        assert hold, f"let go at {0.1 * k:.1f} s with the mover at {slow.x_m:.2f} m"
    assert g.ignored == {}


def test_a_held_rover_stays_held_for_a_mover_it_would_close_on_once_let_go():
    # 1.5 m east, crossing north at 0.3 m/s: harmless to a rover standing still (not closing,
    # gap 1.0 m), but one driving east at 1 m/s would meet it in 1.38 s with the gaps
    # overlapping (closest centres 0.43 m apart, radii 0.5 m)
    crossing = Track(x_m=1.5, y_m=0.0, r_m=0.2, vy_mps=0.3, hits=5, moved_in=2)
    g = _guard(clear_s=0.5)
    assert g.check([crossing], [crossing], ROVER, 10.0, holding=True) == (True, None)
    assert g.check([crossing], [crossing], ROVER, 10.6, holding=True) == (False, None)
    g = _guard(clear_s=0.5)
    for t in (10.0, 10.6, 11.2):
        assert g.check([crossing], [crossing], ROVER, t, holding=True,
                       resume_v=(1.0, 0.0)) == (True, None)
    # driving away from it, or not holding (a moving rover is judged at its own velocity)
    g = _guard(clear_s=0.5)
    assert g.check([crossing], [crossing], ROVER, 10.0, holding=True,
                   resume_v=(-1.0, 0.0)) == (True, None)
    assert g.check([crossing], [crossing], ROVER, 10.6, holding=True,
                   resume_v=(-1.0, 0.0)) == (False, None)
    assert _guard().check([crossing], [crossing], ROVER, 10.0, holding=False,
                          resume_v=(1.0, 0.0)) == (False, None)
