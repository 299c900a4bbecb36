"""Router, clients and `watch` as real processes / sessions on loopback."""

import json
import subprocess
import threading

import pymap3d
import pytest

from companion.bus import ZenohBus
from companion.shared_obstacles import SharedObstacles
from companion.zenoh_config import open_session

from zenoh_helpers import Collector, Proc, rover_planner, wait_until

pytestmark = pytest.mark.zenoh

HOME = (-35.363262, 149.165237, 584.0)


def _watch_once(*connect_args, timeout_s=5.0):
    return subprocess.run(rover_planner("watch", *connect_args, "--once", "--json",
                                        "--timeout-s", str(timeout_s)),
                          capture_output=True, text=True, timeout=60)


def _publish_until(bus, cond, what):
    def step():
        bus.publish_state({"x_m": float(bus.sysid), "y_m": 2.0, "mode": "AUTO", "armed": True})
        return cond()
    return wait_until(step, what=what)


def test_router_routes_between_two_clients(endpoint):
    with Proc(rover_planner("router", "--listen", endpoint)) as router:
        assert router.wait_line("ready router") == f"ready router {endpoint}"
        lat2, lon2, _ = pymap3d.enu2geodetic(10.0, 0.0, 0.0, *HOME)
        with ZenohBus(1, mode="client", connect=[endpoint], home_latlon=HOME) as a, \
             ZenohBus(2, mode="client", connect=[endpoint], home_latlon=(lat2, lon2, HOME[2])) as b:
            got = Collector()
            a.session.declare_subscriber("rover/2/planner/state", got)
            _publish_until(b, lambda: got.by_key("rover/2/planner/state"), "b's state at a")
            assert json.loads(got.by_key("rover/2/planner/state")[-1])["sysid"] == 2
            # queries and peer obstacles cross the router too
            replies = [str(r.ok.key_expr) for r in a.session.get("rover/2/planner/state", timeout=5)]
            assert replies == ["rover/2/planner/state"]
            received = []
            a.on_peer_obstacles(received.append)
            wait_until(lambda: b.publish_obstacles({"obstacles": [
                {"x_m": 0.0, "y_m": 3.0, "radius_m": 0.5, "seen_unix_s": 50.0}]}) and received,
                what="b's obstacles at a")
            shared = SharedObstacles(1, HOME)
            shared.ingest(received[-1], now_unix_s=51.0)
            assert shared.circles(51.0)[0] == pytest.approx((10.0, 3.0, 0.5), abs=1e-3)
            # and watch, a third client, sees both rovers
            a.publish_state({"x_m": 1.0, "y_m": 2.0, "mode": "AUTO", "armed": True})
            res = _watch_once("--zenoh-mode", "client", "--connect", endpoint)
            assert res.returncode == 0, res.stderr
            out = json.loads(res.stdout)
            assert out["schema"] == 1 and set(out["rovers"]) == {"1", "2"}
            assert out["rovers"]["2"]["x_m"] == 2.0 and out["rovers"]["1"]["mode"] == "AUTO"
        assert router.stop() == 0


def test_client_retries_until_router_is_up(endpoint):
    result = {}

    def open_late():
        try:
            result["session"] = open_session("client", [endpoint], timeout_s=30.0,
                                             first_delay_s=0.05, max_delay_s=0.2)
        except Exception as exc:  # reported below
            result["error"] = exc

    t = threading.Thread(target=open_late)
    t.start()
    try:
        with Proc(rover_planner("router", "--listen", endpoint)) as router:
            router.wait_line("ready router")
            t.join(30)
            assert "error" not in result, result.get("error")
            assert result["session"].info.routers_zid()
    finally:
        t.join(30)
        if "session" in result:
            result["session"].close()


def test_client_open_gives_up_after_its_timeout(endpoint):
    import zenoh

    with pytest.raises(zenoh.ZError):
        open_session("client", [endpoint], timeout_s=0.3, first_delay_s=0.05)


def test_watch_once_json_sees_a_publisher_in_peer_mode(endpoint):
    with ZenohBus(4, listen=[endpoint]) as bus:
        bus.publish_state({"x_m": 3.0, "y_m": 4.0, "mode": "HOLD", "armed": False})
        res = _watch_once("--connect", endpoint)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out == {"schema": 1, "rovers": {"4": {**out["rovers"]["4"], "x_m": 3.0, "y_m": 4.0,
                                                 "mode": "HOLD", "sysid": 4, "schema": 1}}}


def test_watch_once_exits_1_when_no_rover(endpoint):
    res = _watch_once("--connect", endpoint, timeout_s=1.0)
    assert res.returncode == 1
    assert json.loads(res.stdout) == {"schema": 1, "rovers": {}}
    res = _watch_once("--zenoh-mode", "client", "--connect", endpoint, timeout_s=1.0)
    assert res.returncode == 1


def test_watch_rover_filter(endpoint):
    with ZenohBus(4, listen=[endpoint]) as a, ZenohBus(5, connect=[endpoint]) as b:
        a.publish_state({"x_m": 1.0})
        b.publish_state({"x_m": 2.0})
        res = subprocess.run(rover_planner("watch", "--connect", endpoint, "--rover", "5",
                                           "--once", "--json"),
                             capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert list(json.loads(res.stdout)["rovers"]) == ["5"]


def test_router_rejects_a_taken_port(endpoint):
    with Proc(rover_planner("router", "--listen", endpoint)) as first:
        first.wait_line("ready router")
        res = subprocess.run(rover_planner("router", "--listen", endpoint), capture_output=True,
                             text=True, timeout=60)
    assert res.returncode == 2 and "cannot start the router" in res.stderr
