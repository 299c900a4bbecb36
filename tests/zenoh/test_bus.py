"""ZenohBus over real loopback sessions: every key, the queryable, goals, liveliness, peers."""

import json

import numpy as np
import pymap3d
import pytest

from companion import bus_payloads as bp
from companion.bus import ZenohBus
from companion.shared_obstacles import SharedObstacles

from zenoh_helpers import Collector, wait_until

pytestmark = pytest.mark.zenoh

HOME = (-35.363262, 149.165237, 584.0)


@pytest.fixture
def bus_and_peer(endpoint, peer_factory):
    """A ZenohBus (sysid 7) listening on `endpoint` and a plain peer session connected to it."""
    bus = ZenohBus(7, listen=[endpoint], home_latlon=HOME, min_map_interval_s=0.0)
    try:
        peer = peer_factory(connect=[endpoint])
        wait_until(lambda: peer.info.peers_zid(), what="peer connected to the bus")
        yield bus, peer
    finally:
        bus.close()


def _publish_all(bus):
    bus.publish_state({"x_m": 1.5, "y_m": -2.0, "yaw_rad": 0.1, "mode": "AUTO", "armed": True,
                       "goal": {"x_m": 10.0, "y_m": 5.0}, "route_age_s": 0.2, "cycle_s": 0.01,
                       "counters": {"replans": 3}})
    bus.publish_path({"points": [[0.0, 0.0], [3.0, 4.0]], "global": [[0.0, 0.0], [3.0, 4.0]],
                      "local": [[0.0, 0.0], [1.0, 1.0]]})
    occ = np.zeros((4, 6), bool)
    occ[1, 2] = True
    bus.publish_map(occ, stamp_s=12.0)
    bus.publish_event("replanned", reason="new obstacle")
    bus.publish_obstacles({"obstacles": [{"x_m": 2.0, "y_m": 3.0, "radius_m": 0.3,
                                          "seen_unix_s": 1000.0}]})
    return occ


def test_every_key_published_with_documented_payload(bus_and_peer):
    bus, peer = bus_and_peer
    got = Collector()
    peer.declare_subscriber("rover/7/planner/*", got)
    # a subscription takes a moment to reach the publisher: publish until the first arrives
    wait_until(lambda: bus.publish_state({"x_m": 0.0}) or got.by_key("rover/7/planner/state"),
               what="first state sample")
    occ = _publish_all(bus)
    for leaf in bp.PLANNER_LEAVES:
        wait_until(lambda: got.by_key(f"rover/7/planner/{leaf}"), what=f"planner/{leaf}")
    state = json.loads(got.by_key("rover/7/planner/state")[-1])
    assert state["schema"] == 1 and state["sysid"] == 7 and state["mode"] == "AUTO"
    assert state["x_m"] == 1.5 and state["counters"] == {"replans": 3}
    assert isinstance(state["time_unix_s"], float)
    path = json.loads(got.by_key("rover/7/planner/path")[-1])
    assert path["schema"] == 1 and path["points"] == [[0.0, 0.0], [3.0, 4.0]]
    assert path["local"] == [[0.0, 0.0], [1.0, 1.0]]
    lat, lon = path["points_latlon"][1]
    assert pymap3d.geodetic2enu(lat, lon, HOME[2], *HOME)[:2] == pytest.approx((3.0, 4.0), abs=1e-6)
    m = json.loads(got.by_key("rover/7/planner/map")[-1])
    assert m["schema"] == 1 and m["stamp_s"] == 12.0
    assert np.array_equal(bp.decode_map(m)[0], occ)
    ev = json.loads(got.by_key("rover/7/planner/events")[-1])
    assert (ev["schema"], ev["kind"], ev["reason"], ev["seq"]) == (1, "replanned", "new obstacle", 1)
    ob = bp.parse_obstacles(got.by_key("rover/7/planner/obstacles")[-1])
    o = ob["obstacles"][0]
    assert pymap3d.geodetic2enu(o["lat_deg"], o["lon_deg"], HOME[2], *HOME)[:2] == \
        pytest.approx((2.0, 3.0), abs=1e-6)


def test_queryable_answers_latest_of_each(bus_and_peer):
    bus, peer = bus_and_peer
    occ = _publish_all(bus)
    bus.publish_event("hold", reason="telemetry stale")
    replies = {}
    for r in peer.get("rover/*/planner/**", timeout=5.0):
        replies[str(r.ok.key_expr)] = json.loads(r.ok.payload.to_bytes())
    assert set(replies) == {f"rover/7/planner/{leaf}" for leaf in bp.PLANNER_LEAVES}
    assert replies["rover/7/planner/events"]["kind"] == "hold"      # the last event only
    assert replies["rover/7/planner/events"]["seq"] == 2
    assert np.array_equal(bp.decode_map(replies["rover/7/planner/map"])[0], occ)
    only_state = [str(r.ok.key_expr) for r in peer.get("rover/7/planner/state", timeout=5.0)]
    assert only_state == ["rover/7/planner/state"]


def test_map_rate_limited(endpoint):
    with ZenohBus(3, listen=[endpoint], min_map_interval_s=60.0) as bus:
        assert bus.publish_map(np.zeros((2, 2), bool), 0.0) is True
        assert bus.publish_map(np.zeros((2, 2), bool), 0.1) is False
        assert bus.stats["maps_skipped"] == 1


def test_goal_valid_and_invalid(bus_and_peer):
    bus, peer = bus_and_peer
    goals = []
    bus.on_goal(goals.append)
    events = Collector()
    peer.declare_subscriber("rover/7/planner/events", events)
    wait_until(lambda: peer.put("rover/7/goal", b'{"schema":1,"x_m":4,"y_m":5}') or goals,
               what="first goal")
    assert goals[0] == bp.Goal(4.0, 5.0)
    lat, lon, _ = pymap3d.enu2geodetic(-6.0, 8.0, 0.0, *HOME)
    peer.put("rover/7/goal", json.dumps({"schema": 1, "lat_deg": lat, "lon_deg": lon}))
    wait_until(lambda: any(g.lat_deg is not None for g in goals), what="lat/lon goal")
    g = [g for g in goals if g.lat_deg is not None][0]
    assert (g.x_m, g.y_m) == pytest.approx((-6.0, 8.0), abs=1e-6)
    n_goals = len(goals)
    peer.put("rover/7/goal", b'{"schema":1,"x_m":"far","y_m":2}')
    peer.put("rover/7/goal", b'garbage')

    def rejected():
        evs = [json.loads(p) for p in events.by_key("rover/7/planner/events")]
        return [e for e in evs if e["kind"] == "goal_rejected"]
    wait_until(lambda: len(rejected()) == 2, what="two goal_rejected events")
    reasons = [e["reason"] for e in rejected()]
    assert "'x_m' must be a number" in reasons[0] and "not JSON" in reasons[1]
    assert rejected()[1]["payload"] == "garbage"
    assert len(goals) == n_goals and bus.stats["goals_rejected"] == 2
    evs = [json.loads(p) for p in events.by_key("rover/7/planner/events")]
    assert any(e["kind"] == "goal_received" and e["x_m"] == 4.0 for e in evs)


def test_liveliness_token_seen_and_gone(endpoint, peer_factory):
    bus = ZenohBus(9, listen=[endpoint])
    try:
        peer = peer_factory(connect=[endpoint])
        def alive():
            return [str(r.ok.key_expr) for r in peer.liveliness().get("rover/*/alive", timeout=2.0)
                    if r.ok is not None]
        assert wait_until(alive, what="liveliness token") == ["rover/9/alive"]
        changes = Collector()
        peer.liveliness().declare_subscriber("rover/*/alive", changes)
    finally:
        bus.close()
    wait_until(lambda: changes.items, what="token undeclared on close")
    assert not alive()


def test_peer_obstacles_from_other_sysid_converted_to_our_enu(endpoint):
    # rover 2's home is 30 m east, 10 m south of rover 1's
    lat2, lon2, _ = pymap3d.enu2geodetic(30.0, -10.0, 0.0, *HOME)
    shared = SharedObstacles(1, HOME, max_age_s=30.0)
    received = []
    with ZenohBus(1, listen=[endpoint], home_latlon=HOME) as bus1, \
         ZenohBus(2, connect=[endpoint], home_latlon=(lat2, lon2, HOME[2])) as bus2:
        bus1.on_peer_obstacles(received.append)
        bus1.publish_obstacles({"obstacles": [{"x_m": 0.0, "y_m": 0.0, "radius_m": 9.0,
                                               "seen_unix_s": 1.0}]})   # our own: ignored

        def publish_and_check():
            bus2.publish_obstacles({"obstacles": [{"x_m": 1.0, "y_m": 2.0, "radius_m": 0.4,
                                                   "seen_unix_s": 1000.0}]})
            return received
        wait_until(publish_and_check, what="rover 2's obstacles at rover 1")
    assert {r["sysid"] for r in received} == {2}
    assert shared.ingest(received[0], now_unix_s=1001.0) == 1
    (x_m, y_m, r_m), = shared.circles(1001.0)
    assert (x_m, y_m, r_m) == pytest.approx((31.0, -8.0, 0.4), abs=1e-3)


def test_close_is_idempotent_and_publish_after_close_is_harmless(endpoint):
    bus = ZenohBus(5, listen=[endpoint])
    bus.close()
    bus.close()
    bus.publish_state({"x_m": 1.0})
    assert bus.closed


def test_bus_from_args(endpoint):
    import argparse

    from companion.bus import add_zenoh_arguments, bus_from_args

    p = argparse.ArgumentParser()
    add_zenoh_arguments(p)
    assert bus_from_args(p.parse_args(["--no-zenoh"]), 1) is None
    args = p.parse_args(["--zenoh-listen", endpoint])
    with bus_from_args(args, 8, home_latlon=HOME) as bus:
        assert bus.sysid == 8 and bus.home_latlon == HOME


def test_map_burst_to_a_slow_subscriber_loses_nothing(bus_and_peer):
    """Blocking congestion control: zenoh's default would drop some of these (bench zenoh)."""
    import threading
    import time

    bus, peer = bus_and_peer
    lock, seen = threading.Lock(), []

    def slow(sample):
        time.sleep(0.01)
        with lock:
            seen.append(json.loads(sample.payload.to_bytes())["stamp_s"])
    peer.declare_subscriber("rover/7/planner/map", slow)
    grid = np.random.default_rng(0).random((1000, 1000)) < 0.5    # ~167 kB of base64
    wait_until(lambda: bus.publish_map(grid, -1.0) and seen, what="first map")
    for i in range(120):
        bus.publish_map(grid, float(i))
    wait_until(lambda: 119.0 in seen, timeout_s=30.0, what="the last of 120 maps")
    assert [s for s in seen if s >= 0.0] == [float(i) for i in range(120)]


def test_fleet_obstacles_share_and_merge(endpoint):
    from companion.shared_obstacles import FleetObstacles

    with ZenohBus(1, listen=[endpoint], home_latlon=HOME) as bus1, \
         ZenohBus(2, connect=[endpoint], home_latlon=HOME) as bus2:
        fleet1 = FleetObstacles(bus1, 1)
        fleet1.set_home(*HOME)
        fleet2 = FleetObstacles(bus2, 2, share_period_s=0.0)
        occ = np.zeros((20, 20), bool)
        occ[10, 15] = True                      # a cell centred on (15.5, 10.5) at 1 m
        occ[2, 2] = True                        # (2.5, 2.5): where rover 1 stands

        def shared():
            fleet2.share(occ, 1.0, (0.0, 0.0), movers=[{"x_m": 8.5, "y_m": 8.5, "radius_m": 0.3}])
            return len(fleet1.circles()) == 3
        wait_until(shared, what="rover 2's obstacles merged at rover 1")
        centres = sorted((round(x, 2), round(y, 2)) for x, y, _ in fleet1.circles())
        assert centres == [(2.5, 2.5), (8.5, 8.5), (15.5, 10.5)]
        # the one on rover 1 itself is dropped; the mask blocks the others' cells
        near = fleet1.circles(near_m=(2.4, 2.6))
        assert sorted(round(c[0], 1) for c in near) == [8.5, 15.5]
        xs = ys = np.arange(20) + 0.5
        mask = fleet1.mask(xs, ys, inflate_m=0.3, near_m=(2.4, 2.6))
        assert mask[10, 15] and mask[8, 8] and not mask[2, 2]
        assert not fleet2.circles()              # rover 2 ignores its own payloads
