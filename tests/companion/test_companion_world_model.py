"""World model from synthetic OBSTACLE_DISTANCE messages (real pymavlink message objects)."""

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

from companion.config import WorldConfig
from companion.world_model import (FRAME_BODY_FRD, UINT16_MAX, WorldModel,
                                   decode_obstacle_distance)
from planner.grid import GridMap

MAX_CM = 1200


def scan_msg(distances, increment_f=5.0, angle_offset=0.0, frame=FRAME_BODY_FRD, increment=0):
    return mav.MAVLink_obstacle_distance_message(
        0, mav.MAV_DISTANCE_SENSOR_LASER, list(distances), increment, 20, MAX_CM,
        increment_f, angle_offset, frame)


def ring(default=MAX_CM + 1, **sectors):
    d = [default] * 72
    for k, v in sectors.items():
        d[int(k[1:])] = v
    return d


def model(cfg=WorldConfig()):
    return WorldModel((-15.0, -15.0), (300, 300), cfg)


def test_decode_body_frame_angles():
    # sector 0 = nose; sector 18 = 90 deg clockwise of the nose (right side)
    s = decode_obstacle_distance(scan_msg(ring(s0=500, s18=300)), yaw_enu_rad=math.pi / 2)
    assert len(s.angle_rad) == 72
    assert s.angle_rad[0] == pytest.approx(math.pi / 2)          # nose north
    assert s.angle_rad[18] == pytest.approx(0.0, abs=1e-9)        # right side = east
    assert s.range_m[0] == pytest.approx(5.0)
    assert not s.nothing[0] and s.nothing[1]


def test_decode_north_frame_ignores_yaw():
    s = decode_obstacle_distance(scan_msg(ring(s0=500), frame=0), yaw_enu_rad=0.3)
    assert s.angle_rad[0] == pytest.approx(math.pi / 2)


def test_decode_increment_and_offset_and_no_data():
    d = [UINT16_MAX] * 72
    d[0] = 400
    d[1] = 800
    s = decode_obstacle_distance(scan_msg(d, increment_f=0.0, increment=10, angle_offset=-5.0),
                                 yaw_enu_rad=0.0)
    # 10 deg sectors: 36 used, the rest ignored; UINT16_MAX skipped
    assert len(s.angle_rad) == 2
    assert s.angle_rad[0] == pytest.approx(math.radians(5.0))    # offset -5 deg cw = 5 deg ccw
    assert s.angle_rad[1] == pytest.approx(math.radians(-5.0))
    assert s.half_width_rad == pytest.approx(math.radians(5.0))


def test_decode_out_of_range_counted_and_close_is_obstacle():
    s = decode_obstacle_distance(scan_msg(ring(s0=5000, s1=0, s2=10)), yaw_enu_rad=0.0)
    assert s.bad_readings == 1 and len(s.angle_rad) == 71
    assert s.close_readings == 2
    assert s.range_m[0] == pytest.approx(0.2) and not s.nothing[0]


def test_decode_rejects_zero_increment():
    assert decode_obstacle_distance(scan_msg(ring(), increment_f=0.0, increment=0), 0.0) is None


def test_hit_lands_in_the_right_enu_cell():
    wm = model()
    # rover at origin facing east (ENU yaw 0): nose sector 0 sees 3 m -> obstacle at (3, 0)
    wm.integrate(scan_msg(ring(s0=300)), 0.0, 0.0, 0.0, now_s=0.0)
    assert wm.is_blocked_m(3.0, 0.0)
    # sector 18 (right of an east-facing rover) points south; the surface at 2 m is the near
    # edge of the obstacle, so the cell behind y = -2 m is blocked, not the free one before it
    wm2 = model()
    wm2.integrate(scan_msg(ring(s18=200)), 0.0, 0.0, 0.0, now_s=0.0)
    assert wm2.is_blocked_m(0.0, -2.05)
    assert not wm2.is_blocked_m(0.0, -1.95)
    assert not wm2.is_blocked_m(0.0, 2.0)


def test_ray_clearing_removes_moving_obstacle_ghost():
    wm = model()
    for k in range(5):
        wm.integrate(scan_msg(ring(s0=300)), 0.0, 0.0, 0.0, now_s=0.1 * k)
    assert wm.is_blocked_m(3.0, 0.0)
    # the obstacle moved away: the wedge now shows nothing within range
    for k in range(5, 10):
        wm.integrate(scan_msg(ring()), 0.0, 0.0, 0.0, now_s=0.1 * k)
    assert not wm.is_blocked_m(3.0, 0.0)
    assert not wm.occupied().any()


def test_reading_behind_obstacle_clears_only_in_front():
    wm = model()
    wm.integrate(scan_msg(ring(s0=600)), 0.0, 0.0, 0.0, now_s=0.0)
    wm.integrate(scan_msg(ring(s0=300)), 0.0, 0.0, 0.0, now_s=0.1)
    # the farther hit at 6 m lies behind the new one: not seen, not cleared
    assert wm.is_blocked_m(6.0, 0.0) and wm.is_blocked_m(3.0, 0.0)


def test_no_data_sectors_leave_cells_alone():
    wm = model()
    wm.integrate(scan_msg(ring(s0=300)), 0.0, 0.0, 0.0, now_s=0.0)
    wm.integrate(scan_msg(ring(default=UINT16_MAX)), 0.0, 0.0, 0.0, now_s=0.1)
    assert wm.is_blocked_m(3.0, 0.0)


def test_decay_forgets_unseen_cells():
    cfg = WorldConfig(decay_s=2.0)
    wm = model(cfg)
    wm.integrate(scan_msg(ring(s0=300)), 0.0, 0.0, 0.0, now_s=0.0)
    assert wm.is_blocked_m(3.0, 0.0)
    # later scans from far away (out of range of that cell) never see it again
    for k in range(1, 12):
        wm.integrate(scan_msg(ring(default=UINT16_MAX, s36=MAX_CM + 1)), -14.0, -14.0, 0.0,
                     now_s=float(k))
    assert not wm.is_blocked_m(3.0, 0.0)


def test_prior_map_and_inflation_budget():
    # 20 x 20 m prior map at 1 m with a wall gap of 2 m at x in [9, 11)
    occ = np.zeros((20, 20), dtype=bool)
    occ[10, :9] = True
    occ[10, 11:] = True
    prior = GridMap(occ, resolution=1.0, origin=(0.0, 0.0))
    cfg = WorldConfig(resolution_m=0.1, rover_radius_m=0.3, margin_m=0.1)
    wm = WorldModel.around([(0.0, 0.0), (20.0, 20.0)], cfg)
    wm.add_prior_map(prior)
    assert wm.is_blocked_m(5.5, 10.5) and not wm.is_blocked_m(10.0, 10.5)
    g = wm.planning_grid()
    assert g.is_free(*g.world_to_cell(10.0, 10.5))          # the gap's middle stays free
    assert not g.is_free(*g.world_to_cell(8.75, 10.5))      # within 0.4 m of the wall: inflated
    assert wm.route_is_clear([(10.0, 5.0), (10.0, 15.0)])
    assert not wm.route_is_clear([(5.0, 5.0), (5.0, 15.0)])


def walled_model(size_m, wall_y_m):
    """A model on [0, size_m]^2 at 0.1 m (rover 0.3 m, margin 0.1 m) with a 1 m prior-map
    wall across it at y in [wall_y_m, wall_y_m + 1)."""
    occ = np.zeros((size_m, size_m), dtype=bool)
    occ[wall_y_m, :] = True
    cfg = WorldConfig(resolution_m=0.1, rover_radius_m=0.3, margin_m=0.1)
    wm = WorldModel.around([(0.0, 0.0), (float(size_m), float(size_m))], cfg)
    wm.add_prior_map(GridMap(occ, resolution=1.0, origin=(0.0, 0.0)))
    return wm


def test_open_sensed_around_clears_only_sensed_cells():
    # a sensed hit 0.2 m from a goal blocks it; a prior-map wall 0.2 m from another does too
    wm = walled_model(20, 10)
    cfg = wm.cfg
    i, j = wm._cells_of(5.25, 5.05)
    wm.logodds[j, i] = cfg.l_max
    wm._refresh_hard(*wm._window(5.25, 5.05, 1.0))
    hard = wm.hard_grid()

    def cell(x, y):
        i, j = wm._cells_of(x, y)
        return int(j), int(i)

    assert hard[cell(5.05, 5.05)] and hard[cell(5.05, 9.85)]
    assert wm.open_sensed_around(hard, 5.05, 5.05)
    assert not hard[cell(5.05, 5.05)]
    assert hard[cell(5.45, 5.05)]    # beyond the rover radius of the goal: left as it is
    assert not wm.open_sensed_around(hard, 5.05, 9.85)   # only the static layer blocks it
    assert hard[cell(5.05, 9.85)]


@pytest.mark.parametrize("offset_m", [0.0, 0.03, 0.05, 0.07])
def test_minimum_gap_stays_passable(offset_m):
    # gap of exactly 2 * radius + 0.5 m between two walls, placed at sub-cell offsets
    cfg = WorldConfig()
    gap = 2 * cfg.rover_radius_m + 0.5
    wm = WorldModel((0.0, 0.0), (100, 100), cfg)
    x0 = 4.0 + offset_m
    xs = wm.xs_m
    occ = np.zeros(wm.shape, dtype=bool)
    occ[:, xs < x0] = True
    occ[:, xs > x0 + gap] = True
    wm.add_prior_map(GridMap(occ, cfg.resolution_m, (0.0, 0.0)))
    g = wm.planning_grid()
    row = g.occupied[50]
    assert not row.all(), "a gap of 2r + 0.5 m was closed by the inflation"


def test_fence_rasterised():
    wm = WorldModel((-5.0, -5.0), (300, 300), WorldConfig())
    wm.add_fence({"inclusion": [[(0, 0), (20, 0), (20, 20), (0, 20)]],
                  "exclusion": [], "inclusion_circles": [], "exclusion_circles": [(10, 10, 1.0)]})
    assert wm.is_blocked_m(-1.0, 5.0)        # outside the inclusion polygon
    assert not wm.is_blocked_m(5.0, 5.0)
    assert wm.is_blocked_m(10.2, 10.0)       # inside the exclusion circle


def circle_ring(cx, cy, r, px=0.0, py=0.0, yaw=0.0):
    """OBSTACLE_DISTANCE distances for one disc, min range over 11 rays per 5 deg wedge."""
    d = ring()
    for s in range(72):
        best = math.inf
        for k in np.linspace(-2.5, 2.5, 11):
            a = yaw - math.radians(5 * s + k)          # body FRD clockwise -> ENU angle
            ux, uy = math.cos(a), math.sin(a)
            fx, fy = cx - px, cy - py
            t = fx * ux + fy * uy
            h2 = fx * fx + fy * fy - t * t
            if t > 0 and h2 <= r * r:
                best = min(best, t - math.sqrt(r * r - h2))
        if best * 100 <= MAX_CM:
            d[s] = int(round(best * 100))
    return d


def test_tracker_estimates_mover_velocity():
    wm = model()
    # a 0.3 m disc 4 m east of the rover moving north at 0.5 m/s; rover static at the origin
    for k in range(25):
        t = 0.1 * k
        wm.integrate(scan_msg(circle_ring(4.0, -1.0 + 0.5 * t, 0.3)), 0.0, 0.0, 0.0, now_s=t)
    movers = wm.movers()
    assert len(movers) == 1
    m = movers[0]
    assert m.vy_mps == pytest.approx(0.5, abs=0.25)
    assert abs(m.vx_mps) < 0.25
    assert m.x_m == pytest.approx(4.0, abs=0.4)
    assert m.y_m == pytest.approx(0.2, abs=0.4)


def test_moving_disc_leaves_no_ghost():
    wm = model()
    for k in range(40):
        t = 0.1 * k
        wm.integrate(scan_msg(circle_ring(3.0, -2.0 + 0.5 * t, 0.3)), 0.0, 0.0, 0.0, now_s=t)
    occ = wm.occupied()
    ys = wm.ys_m[np.nonzero(occ)[0]]
    # only cells near the disc's last position (y = -0.05) may stay blocked
    assert ys.size > 0 and ys.min() > -0.05 - 0.6


def test_static_wall_is_not_a_mover():
    wm = model()
    d = ring()
    for s in range(-8, 9):     # a wall 3 m east spanning +-40 deg
        d[s % 72] = int(round(300 / math.cos(math.radians(5 * s))))
    for k in range(10):
        wm.integrate(scan_msg(d), 0.0, 0.0, 0.0, now_s=0.1 * k)
    assert wm.movers() == []


def test_incremental_hard_grid_matches_full_dilation():
    from companion.world_model import _dilate

    wm = model()
    for k in range(30):
        t = 0.1 * k
        wm.integrate(scan_msg(circle_ring(3.0, -2.0 + 0.5 * t, 0.3)), 0.0, 0.0, 0.0, now_s=t)
    full = _dilate(wm.logodds > wm.cfg.l_occupied, wm._hard_disk)
    inner = (slice(2, -2), slice(2, -2))   # radius 0.3 m at 0.1 m: a 2-cell border band
    assert np.array_equal(wm.hard_grid()[inner], (wm._static_hard | full)[inner])


def test_forget_sensed_keeps_the_near_map_and_the_prior_map():
    from companion.world_model import _dilate

    wm = walled_model(30, 20)
    cfg = wm.cfg
    wm.integrate(scan_msg(ring(s0=150, s36=600)), 10.0, 10.0, 0.0, now_s=0.0)  # east 1.5, west 6 m
    assert wm.is_blocked_m(11.55, 10.05) and wm.is_blocked_m(3.95, 10.05)
    n = wm.forget_sensed(10.0, 10.0, 2.0)
    assert n > 0
    assert wm.is_blocked_m(11.55, 10.05)          # within 2 m: kept
    assert not wm.is_blocked_m(3.95, 10.05)       # 6 m off: unknown again
    assert wm.logodds[wm._cells_of(3.95, 10.05)[::-1]] == 0.0
    assert wm.is_blocked_m(5.0, 20.5)             # the prior map stays
    full = _dilate((wm.logodds > cfg.l_occupied) & ~wm._near_static, wm._hard_disk)
    assert np.array_equal(wm._sensed_hard, full)


def test_hard_grid_border_agrees_with_route_check():
    # off-grid counts as blocked in the route check; the hard grid's border band says the same
    # of every cell centre: a route the planner can draw is one the check lets through
    wm = model()   # x from -15 m, 0.1 m cells, rover radius 0.3 m
    hard = wm.hard_grid()
    assert hard[:2, :].all() and hard[:, :2].all() and hard[-2:, :].all() and hard[:, -2:].all()
    assert not hard[2:-2, 2:-2].any()
    for i in range(5):   # cell centres 0.05, 0.15, ... m from the west border
        x_m = -15.0 + (i + 0.5) * 0.1
        assert wm.route_is_clear([[x_m, 0.0]]) == (not hard[150, i]), i


def wall_ring(y_wall_m, x0_m, x1_m, px=0.0, py=0.0, yaw=0.0):
    """OBSTACLE_DISTANCE distances for a horizontal wall segment y = y_wall_m, x in [x0, x1]:
    min range over 11 rays per 5 deg wedge (edges included), as a real lidar bins it."""
    d = ring()
    for s in range(72):
        best = math.inf
        for k in np.linspace(-2.5, 2.5, 11):
            a = yaw - math.radians(5 * s + k)
            uy = math.sin(a)
            if abs(uy) < 1e-12:
                continue
            t = (y_wall_m - py) / uy
            x = px + t * math.cos(a)
            if t > 0 and x0_m <= x <= x1_m:
                best = min(best, t)
        if best * 100 <= MAX_CM:
            d[s] = int(round(best * 100))
    return d


def test_route_check_slack_keeps_a_route_that_just_passed():
    # one occupied cell centred at (0.05, 0.05); the rover radius is 0.3 m
    wm = model()
    wm.logodds[wm._cells_of(0.05, 0.05)[::-1]] = wm.cfg.l_max
    assert wm.route_is_clear([[0.05, 0.36]])          # 0.31 m from the centre
    assert not wm.route_is_clear([[0.05, 0.34]])      # 0.29 m
    assert wm.route_is_clear([[0.05, 0.34]], slack_m=0.025)
    assert not wm.route_is_clear([[0.05, 0.32]], slack_m=0.025)   # 0.27 m < 0.275 m


def test_wall_at_a_grazing_angle_is_placed_where_it_is():
    # a wall 1.5 m north of the rover, seen from 1 m to 10 m ahead (5-56 deg off the nose):
    # a reading is the wedge's minimum, so a hit on the sector's centre line would land up to
    # 0.5 m south of the wall; on the wedge edge the neighbour points to, it lands on it
    wm = model()
    wm.integrate(scan_msg(wall_ring(1.5, 1.0, 10.0)), 0.0, 0.0, 0.0, now_s=0.0)
    occ = wm.occupied()
    jj, ii = np.nonzero(occ)
    ys, xs = wm.ys_m[jj], wm.xs_m[ii]
    assert ys.size > 0
    assert ys.min() >= 1.5 - wm.res, "a hit placed in front of the wall"
    assert ys.max() <= 1.5 + wm.res
    # driving along it, the wall fills in (a 5 deg sector cannot show a hole in a wall seen
    # edge-on, so nothing is claimed there until the rover comes level with it)
    for k in range(1, 17):
        wm.integrate(scan_msg(wall_ring(1.5, 1.0, 10.0, px=0.5 * k)), 0.5 * k, 0.0, 0.0,
                     now_s=0.1 * k)
    jj, ii = np.nonzero(wm.occupied())
    ys, xs = wm.ys_m[jj], wm.xs_m[ii]
    assert ys.min() >= 1.5 - wm.res and ys.max() <= 1.5 + wm.res
    covered = np.unique(np.floor(xs[(xs > 2.0) & (xs < 8.0)] / 0.5))
    assert len(covered) == 12


@pytest.mark.parametrize("x_end_m", [2.0, 2.3, 2.6])
def test_near_wall_end_is_drawn_on_into_its_wedge(x_end_m):
    # the wall y = 1.5 m ends at x_end_m, inside a 5 deg wedge whose reading (its minimum) only
    # says the wall reaches into that wedge: near the rover it is drawn on past the wedge's
    # point, by one wedge width at most and never past the wedge's far edge
    def reach(cfg):
        wm = model(cfg)
        wm.integrate(scan_msg(wall_ring(1.5, 0.5, x_end_m)), 0.0, 0.0, 0.0, now_s=0.0)
        return wm.xs_m[np.nonzero(wm.occupied())[1]].max()

    drawn, points_only = reach(WorldConfig()), reach(WorldConfig(end_extend_max_m=0.0))
    width_m = math.hypot(x_end_m, 1.5) * math.radians(5.0)
    bearing_deg = math.degrees(math.atan2(1.5, x_end_m))
    far_edge_deg = 5 * math.floor(bearing_deg / 5 - 0.5) + 2.5
    far_x_m = 1.5 / math.tan(math.radians(far_edge_deg))
    assert drawn > points_only
    assert drawn - points_only <= width_m + 0.1
    assert drawn - 0.05 <= far_x_m + 0.1


@pytest.mark.parametrize("x_end_m", [4.0, 4.5, 5.0])
def test_far_wall_end_is_not_drawn_into_its_wedge(x_end_m):
    # beyond end_extend_max_m (3 m) a wedge is wide: drawing a wall on across it would close
    # gaps the rover fits through before it comes near enough to see them
    wm = model()
    wm.integrate(scan_msg(wall_ring(1.5, 0.5, x_end_m)), 0.0, 0.0, 0.0, now_s=0.0)
    xs = wm.xs_m[np.nonzero(wm.occupied())[1]]
    assert xs.max() - 0.5 * wm.res <= x_end_m
    wide = model(WorldConfig(end_extend_max_m=9.0))
    wide.integrate(scan_msg(wall_ring(1.5, 0.5, x_end_m)), 0.0, 0.0, 0.0, now_s=0.0)
    assert wide.xs_m[np.nonzero(wide.occupied())[1]].max() > xs.max()


def test_head_on_wall_stays_on_the_centre_line():
    # a reading that is a local minimum (both neighbours longer) keeps the centre line
    from companion.world_model import nearest_angles

    s = decode_obstacle_distance(scan_msg(wall_ring(3.0, -5.0, 5.0, yaw=math.pi / 2)),
                                 yaw_enu_rad=math.pi / 2)
    first, second = nearest_angles(s)
    k = int(np.argmin(s.range_m[~s.nothing]))
    assert first[k] == pytest.approx(math.pi / 2) and second[k] == pytest.approx(math.pi / 2)


def test_expanded_grid_keeps_what_was_seen_and_the_prior_map():
    occ = np.zeros((20, 20), dtype=bool)
    occ[5:8, 5:8] = True                      # a 0.3 m block at (0.5..0.8, 0.5..0.8) m
    wm = WorldModel((0.0, 0.0), (30, 40), WorldConfig())
    wm.add_prior_map(GridMap(occ, 0.1, (0.0, 0.0)))
    wm.integrate(scan_msg(ring(s0=200)), 1.0, 1.5, 0.0, now_s=0.0)   # a hit at (3.0, 1.5)
    big = wm.expanded((-2.0, -1.0), (5.0, 3.0))
    assert big.origin == pytest.approx((-2.0, -1.0))
    assert big.shape == (40, 70)
    for x, y in ((0.65, 0.65), (3.05, 1.55)):
        assert big.is_blocked_m(x, y) and wm.is_blocked_m(x, y)
    assert not big.is_blocked_m(-1.5, -0.5) and big.contains_m(4.9, 2.9)
    assert np.array_equal(big.occupied()[10:40, 20:60], wm.occupied())


def test_growth_may_help_only_between_regions_that_reach_the_edge():
    wm = WorldModel((0.0, 0.0), (50, 50), WorldConfig())   # 0.1 m cells: 5 m x 5 m
    blocked = np.zeros((50, 50), dtype=bool)
    blocked[20:31, 20] = blocked[20:31, 30] = blocked[20, 20:31] = blocked[30, 20:31] = True
    inside, outside = (2.5, 2.5), (0.5, 0.5)
    # a box: the point inside is walled in whichever side it is named on
    assert wm.growth_may_help(blocked, ("rover", outside), ("goal", inside)) == "goal walled in"
    assert wm.growth_may_help(blocked, ("rover", inside), ("goal", outside)) == "rover walled in"
    # both outside the box: one region, so a failed search was not the grid's size
    assert wm.growth_may_help(blocked, ("rover", outside), ("goal", (4.5, 4.5))) == "same region"
    # a wall from edge to edge parts them: the way round may lie beyond the grid
    wall = np.zeros((50, 50), dtype=bool)
    wall[:, 25] = True
    assert wm.growth_may_help(wall, ("rover", (0.5, 2.5)), ("goal", (4.5, 2.5))) is None
    # a diagonal pinch joins nothing for a search that never cuts corners
    pinch = wall.copy()
    pinch[:, 25] = False
    pinch[:25, 25] = pinch[25:, 26] = True   # (24, 25) and (25, 26) touch only at a corner
    assert wm.growth_may_help(pinch, ("rover", (0.5, 2.5)), ("goal", (4.5, 2.5))) is None


def test_occluding_edge_keeps_the_centre_line():
    # sector 1 reads 8 m beside sector 0's 3 m: a jump no single surface makes across 5 deg,
    # so sector 0 is an occluder's edge and says nothing of where in sector 1 the far wall is
    from companion.world_model import nearest_angles

    s = decode_obstacle_distance(scan_msg(ring(s0=300, s1=800, s2=820)), yaw_enu_rad=0.0)
    first, second = nearest_angles(s)
    hit_angles = s.angle_rad[~s.nothing]
    k1 = int(np.argmin(np.abs(hit_angles - math.radians(-5.0))))
    assert first[k1] == pytest.approx(math.radians(-5.0)) == second[k1]
    # sector 2 reads a little more than sector 1 on the same wall: its point goes to their edge
    k2 = int(np.argmin(np.abs(hit_angles - math.radians(-10.0))))
    assert first[k2] == pytest.approx(math.radians(-7.5))


def test_post_seen_from_a_passing_rover_is_not_a_mover():
    # a 0.5 m post 3 m north of a rover driving east at 1 m/s: its few hit points jitter and
    # land on cells seen free as the view turns, but the post never gets anywhere
    wm = model()
    for k in range(40):
        px = -2.0 + 0.1 * k
        wm.integrate(scan_msg(circle_ring(0.0, 3.0, 0.5, px=px)), px, 0.0, 0.0, now_s=0.1 * k)
    assert wm.movers() == []
    assert any(t.hits >= 10 for t in wm.tracks)      # it was tracked, just not as a mover


def test_far_hits_beside_a_mapped_wall_are_not_recorded():
    # a mapped wall at x = 6.6 m; a hit 6 m out lies 0.6 m before it (half a 5 deg sector there
    # is 0.26 m sideways, so it may be the wall misplaced): not recorded; at 2 m it is
    occ = np.zeros((300, 300), dtype=bool)
    occ[:, 216:220] = True                       # x = 6.6 .. 7.0 m in the model's frame
    far = model()
    far.add_prior_map(GridMap(occ, 0.1, (-15.0, -15.0)))
    far.integrate(scan_msg(ring(s0=600)), 0.0, 0.0, 0.0, now_s=0.0)
    assert not (far.logodds[150, 205:212] > far.cfg.l_occupied).any()
    near = model()
    near.add_prior_map(GridMap(occ, 0.1, (-15.0, -15.0)))
    near.integrate(scan_msg(ring(s0=200)), 4.0, 0.0, 0.0, now_s=0.0)
    assert near.is_blocked_m(6.05, 0.0) and (near.logodds > near.cfg.l_occupied).any()
