"""Pure payload builders and parsers of the Zenoh bus (no network)."""

import base64
import json
import math

import numpy as np
import pymap3d
import pytest
from hypothesis import given, settings, strategies as st

from companion import bus_payloads as bp
from companion.shared_obstacles import SharedObstacles
from planner import GridMap

HOME = (-35.363262, 149.165237, 584.0)


def test_keys_and_sysid_of_key():
    assert bp.key(3, "planner/state") == "rover/3/planner/state"
    assert bp.sysid_of_key("rover/12/planner/obstacles") == 12
    assert bp.sysid_of_key("robot/1/x") is None
    assert bp.sysid_of_key("rover/x/planner") is None


def test_dumps_is_strict_json_with_nan_as_null_and_numpy_as_python():
    data = bp.dumps({"schema": 1, "a": float("nan"), "b": np.float32(1.5), "c": np.arange(3),
                     "d": np.bool_(True), "e": (1, float("inf"))})
    assert json.loads(data) == {"schema": 1, "a": None, "b": 1.5, "c": [0, 1, 2], "d": True,
                                "e": [1, None]}


def test_state_payload_header_wins_and_fields_pass_through():
    out = bp.state_payload(2, {"x_m": 1.0, "mode": "AUTO", "schema": 9, "sysid": 7}, 100.0)
    assert out == {"x_m": 1.0, "mode": "AUTO", "schema": 1, "sysid": 2, "time_unix_s": 100.0}


def test_path_payload_latlon_round_trips_through_pymap3d():
    pts = [[0.0, 0.0], [10.0, 0.0], [10.0, 20.0]]
    out = bp.path_payload(1, {"points": pts, "global": pts, "local": None}, 5.0, HOME)
    assert out["schema"] == 1 and out["points"] == pts and out["local"] is None
    assert out["points_latlon"][0] == pytest.approx([HOME[0], HOME[1]], abs=1e-12)
    lat, lon = out["points_latlon"][2]
    e, n, _ = pymap3d.geodetic2enu(lat, lon, HOME[2], *HOME)
    assert (e, n) == pytest.approx((10.0, 20.0), abs=1e-6)
    # 20 m north is ~1.8e-4 degrees of latitude
    assert lat - HOME[0] == pytest.approx(20.0 / 111_000, rel=0.01)


def test_path_payload_without_home_has_no_latlon():
    out = bp.path_payload(1, {"points": [[1, 2]]}, 5.0, None)
    assert out["points_latlon"] is None and out["global"] is None


def test_map_round_trip_packbits_layout():
    occ = np.zeros((3, 5), dtype=bool)
    occ[0, 0] = True      # first cell -> MSB of byte 0
    occ[2, 4] = True      # last cell (index 14) -> bit 1 of byte 1
    grid = GridMap(occ, resolution=0.25, origin=(-1.0, 2.0))
    out = bp.map_payload(4, grid, stamp_s=12.5, time_unix_s=1.0)
    assert out["encoding"] == "packbits-base64" and (out["width"], out["height"]) == (5, 3)
    raw = base64.b64decode(out["data"])
    assert raw == bytes([0b1000_0000, 0b0000_0010])
    back, res, origin = bp.decode_map(json.loads(bp.dumps(out)))
    assert np.array_equal(back, occ) and res == 0.25 and origin == (-1.0, 2.0)


@settings(max_examples=30, deadline=None)
@given(st.integers(1, 40), st.integers(1, 40), st.integers(0, 2**32 - 1))
def test_map_round_trip_random(h, w, seed):
    occ = np.random.default_rng(seed).random((h, w)) < 0.3
    back, _, _ = bp.decode_map(bp.map_payload(1, occ, 0.0, 0.0))
    assert np.array_equal(back, occ)


def test_decode_map_rejects_wrong_length():
    out = bp.map_payload(1, np.ones((4, 4), bool), 0.0, 0.0)
    out["width"] = 8
    with pytest.raises(bp.PayloadError, match="needs 4"):
        bp.decode_map(out)


def test_event_payload():
    out = bp.event_payload(1, "hold", 3, 9.0, reason="telemetry stale")
    assert out == {"schema": 1, "sysid": 1, "time_unix_s": 9.0, "kind": "hold", "seq": 3,
                   "reason": "telemetry stale"}
    with pytest.raises(ValueError):
        bp.event_payload(1, "hold", 1, 0.0, schema=5)


def test_parse_goal_enu_and_latlon():
    assert bp.parse_goal(b'{"schema":1,"x_m":3,"y_m":-4.5}') == bp.Goal(3.0, -4.5)
    lat, lon, _ = pymap3d.enu2geodetic(30.0, 40.0, 0.0, *HOME)
    g = bp.parse_goal(json.dumps({"schema": 1, "lat_deg": lat, "lon_deg": lon}), HOME)
    assert (g.x_m, g.y_m) == pytest.approx((30.0, 40.0), abs=1e-6) and g.lat_deg == lat


@pytest.mark.parametrize("payload, why", [
    (b"not json", "not JSON"),
    (b"[1, 2]", "not a JSON object"),
    (b'{"x_m":1,"y_m":2}', "missing 'schema'"),
    (b'{"schema":2,"x_m":1,"y_m":2}', "unsupported schema"),
    (b'{"schema":1}', "missing x_m/y_m or lat_deg/lon_deg"),
    (b'{"schema":1,"x_m":1}', "missing 'y_m'"),
    (b'{"schema":1,"x_m":"1","y_m":2}', "'x_m' must be a number"),
    (b'{"schema":1,"x_m":true,"y_m":2}', "'x_m' must be a number"),
    (b'{"schema":1,"x_m":NaN,"y_m":2}', "'x_m' is not finite"),
    (b'{"schema":1,"x_m":1e9,"y_m":2}', "out of range"),
    (b'{"schema":1,"x_m":1,"y_m":2,"lat_deg":1,"lon_deg":2}', "not both"),
    (b'{"schema":1,"lat_deg":91,"lon_deg":2}', "'lat_deg' = 91.0 out of range"),
    (b'{"schema":1,"x_m":1,"y_m":2,"speed":3}', "unknown fields"),
    (b'{"schema":1,"lat_deg":-35.36,"lon_deg":149.16}', "home position is not known"),
    (b'{"schema":1,"x_m":1,"y_m":2,"pad":"' + b"x" * 5000 + b'"}', "exceeds"),
])
def test_parse_goal_rejects_with_reason(payload, why):
    with pytest.raises(bp.PayloadError, match=why.replace("(", r"\(")):
        bp.parse_goal(payload, None)


def test_obstacles_payload_and_parse():
    obs = [{"x_m": 5.0, "y_m": -3.0, "radius_m": 0.4, "seen_unix_s": 1000.0, "vx_mps": 0.1}]
    out = bp.obstacles_payload(2, obs, 1001.0, HOME)
    parsed = bp.parse_obstacles(bp.dumps(out))
    o = parsed["obstacles"][0]
    e, n, _ = pymap3d.geodetic2enu(o["lat_deg"], o["lon_deg"], HOME[2], *HOME)
    assert (e, n) == pytest.approx((5.0, -3.0), abs=1e-6)
    assert o["radius_m"] == 0.4 and o["seen_unix_s"] == 1000.0 and o["vx_mps"] == 0.1
    assert parsed["home"] == {"lat_deg": HOME[0], "lon_deg": HOME[1], "alt_m": HOME[2]}
    bad = json.loads(bp.dumps(out))
    del bad["obstacles"][0]["seen_unix_s"]
    with pytest.raises(bp.PayloadError, match="seen_unix_s"):
        bp.parse_obstacles(json.dumps(bad))


def _peer_payload(sysid, home, obstacles_enu, t):
    return bp.parse_obstacles(bp.dumps(bp.obstacles_payload(sysid, obstacles_enu, t, home)))


def test_shared_obstacles_converts_between_homes_and_ages():
    # rover 2's home is 50 m east and 20 m north of ours: its (0, 0) is our (50, 20)
    lat2, lon2, _ = pymap3d.enu2geodetic(50.0, 20.0, 0.0, *HOME)
    home2 = (lat2, lon2, HOME[2])
    shared = SharedObstacles(1, HOME, max_age_s=10.0)
    pay = _peer_payload(2, home2, [{"x_m": 0.0, "y_m": 0.0, "radius_m": 0.5, "seen_unix_s": 100.0},
                                   {"x_m": -10.0, "y_m": 5.0, "radius_m": 0.3, "seen_unix_s": 95.0}],
                        100.0)
    assert shared.ingest(pay, now_unix_s=101.0) == 2
    circles = sorted(shared.circles(101.0))
    assert circles[0] == pytest.approx((40.0, 25.0, 0.3), abs=1e-3)
    assert circles[1] == pytest.approx((50.0, 20.0, 0.5), abs=1e-3)
    # the one seen at 95 s ages out after 105 s, the other after 110 s
    assert [c[2] for c in shared.circles(106.0)] == [0.5]
    assert shared.circles(111.0) == []


def test_shared_obstacles_ignores_own_and_keeps_dropped_until_aged():
    shared = SharedObstacles(1, HOME, max_age_s=10.0)
    own = _peer_payload(1, HOME, [{"x_m": 1, "y_m": 1, "radius_m": 1, "seen_unix_s": 0}], 0.0)
    assert shared.ingest(own, 0.0) == 0 and shared.current(0.0) == []
    first = _peer_payload(3, HOME, [{"x_m": 1, "y_m": 1, "radius_m": 1, "seen_unix_s": 0}], 0.0)
    second = _peer_payload(3, HOME, [{"x_m": 7, "y_m": 7, "radius_m": 1, "seen_unix_s": 5}], 5.0)
    shared.ingest(first, 0.0)
    shared.ingest(second, 5.0)
    assert len(shared.current(5.0)) == 2          # the dropped one is still there...
    assert [(round(o.x_m), o.source_sysid) for o in shared.current(10.5)] == [(7, 3)]  # ...until aged


def test_shared_obstacles_stale_payload_items_not_kept():
    shared = SharedObstacles(1, HOME, max_age_s=10.0)
    pay = _peer_payload(2, HOME, [{"x_m": 1, "y_m": 1, "radius_m": 1, "seen_unix_s": 0}], 0.0)
    assert shared.ingest(pay, 50.0) == 0 and shared.current(50.0) == []
    assert math.isclose(shared.max_age_s, 10.0)


def test_obstacles_from_grid_covers_every_occupied_cell():
    from companion.shared_obstacles import obstacles_from_grid

    rng = np.random.default_rng(3)
    occ = rng.random((40, 60)) < 0.05
    res, origin = 0.25, (-2.0, 3.0)
    circles = obstacles_from_grid(occ, res, origin, 7.0, cluster_m=1.0)
    assert 0 < len(circles) < occ.sum()          # clustered: fewer circles than cells
    rows, cols = np.nonzero(occ)
    for r, c in zip(rows, cols):
        x, y = origin[0] + (c + 0.5) * res, origin[1] + (r + 0.5) * res
        # the whole cell (its corners) lies inside some circle
        assert any(math.hypot(x - o["x_m"], y - o["y_m"]) + res * math.sqrt(0.5)
                   <= o["radius_m"] + 1e-9 for o in circles)
    assert all(o["seen_unix_s"] == 7.0 and o["radius_m"] <= 1.5 for o in circles)
    assert obstacles_from_grid(np.zeros((3, 3), bool), 1.0, (0, 0), 0.0) == []


def test_obstacles_from_grid_single_cell_and_nearest_first():
    from companion.shared_obstacles import obstacles_from_grid

    occ = np.zeros((10, 10), bool)
    occ[0, 0] = occ[9, 9] = True
    out = obstacles_from_grid(occ, 1.0, (0.0, 0.0), 1.0, near_m=(9.0, 9.0), max_count=1)
    assert out == [{"x_m": 9.5, "y_m": 9.5, "radius_m": pytest.approx(math.sqrt(0.5)),
                    "seen_unix_s": 1.0}]


def test_circles_mask():
    from companion.shared_obstacles import circles_mask

    xs = np.arange(10) + 0.5       # 1 m cells, 0..10 m
    ys = np.arange(6) + 0.5
    m = circles_mask([(5.0, 3.0, 1.0)], xs, ys, inflate_m=0.0)
    assert m.shape == (6, 10)
    assert set(zip(*np.nonzero(m))) == {(2, 4), (2, 5), (3, 4), (3, 5)}   # centres within 1 m
    grown = circles_mask([(5.0, 3.0, 1.0)], xs, ys, inflate_m=1.0)
    assert grown.sum() > m.sum() and grown[3, 6] and not grown[3, 8]
    assert not circles_mask([(50.0, 3.0, 1.0)], xs, ys).any()
