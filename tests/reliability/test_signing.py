"""With --signing-key, a companion process believes only frames signed with that key.

Autopilot and companion share a key; the autopilot signs everything it sends. Frames from the
autopilot's own ids that are unsigned, or signed with another key, are injected: a position
5 m off, a HEARTBEAT claiming MANUAL and armed, an ATTITUDE turned 1 rad. None may reach the
companion's state (Zenoh planner/state), each is counted; then the autopilot's own (signed)
telemetry reports a move of (1, 0.5) m and the companion follows it.
"""

import time

import pytest
from fake_autopilot import HOME_ALT_MM, KEY, FakeAutopilot, run_companion, wait_until
from fuzz_frames import pack
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rel_geometry import latlon_e7

pytestmark = [pytest.mark.e2e, pytest.mark.zenoh, pytest.mark.timeout(120)]

OTHER_KEY = bytes(range(100, 132))
N_ROUNDS = 40


def signed_with(msg, key: bytes, link_id: int, sysid: int = 1, compid: int = 1) -> bytes:
    """`msg` framed by (sysid, compid) and signed with `key` on `link_id`, timestamp now."""
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.link_id = link_id
    mav.signing.timestamp = int((time.time() - 1420070400) * 100_000)
    return bytes(msg.pack(mav))


def refused(counters: dict, before: dict) -> int:
    """Frames refused by signing (or as bad data) since the `before` state."""
    keys = ("rejected_unsigned", "bad_frames")
    return sum(counters.get(k, 0) - before["counters"].get(k, 0) for k in keys)


def spoofs(t_ms: int) -> list:
    lat, lon = latlon_e7(5.0, 5.0)
    return [
        mavlink.MAVLink_global_position_int_message(t_ms, lat, lon, HOME_ALT_MM, 0, 0, 0, 0, 4500),
        mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_GROUND_ROVER, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
            mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
            0, 4, 3),
        mavlink.MAVLink_attitude_message(t_ms, 0.0, 0.0, 0.5707963, 0, 0, 0),
    ]


@pytest.mark.parametrize("forgery", [
    "unsigned",
    # once blinding: pymavlink stored the stream timestamp before checking the signature
    # (companion.link._check_signature_first); forgeries carry the autopilot's own link id
    "wrong-key",
])
def test_unsigned_and_wrongly_signed_frames_are_ignored_signed_ones_believed(forgery):
    ap = FakeAutopilot(signing_key=KEY)
    with run_companion(ap, "--goal-enu", "10,0", "--signing-key", KEY.hex(), zenoh=True) as comp:
        wait_until(lambda: ap.uploads and ap.mode == 10, 60, "first mission and AUTO (signed)")
        before = wait_until(lambda: (s := comp.state()) and s.get("mode") == "AUTO" and s, 20,
                            "planner/state in AUTO")
        t0 = time.monotonic()
        for _ in range(N_ROUNDS):
            for m in spoofs(ap.boot_ms()):
                if forgery == "unsigned":
                    ap.inject([pack(m, 1, 1)])
                else:
                    ap.inject([signed_with(m, OTHER_KEY, ap.conn.mav.signing.link_id)])
            time.sleep(0.025)
        wait_until(ap.injection_done, 20, "spoofed frames written")
        spoofed = wait_until(lambda: refused(comp.counters(), before) >= 3 * N_ROUNDS
                             and comp.counters(), 10, "forged frames counted as rejected")
        states = [s for t, s in comp.states if t >= t0]
        # the autopilot's own signed telemetry moves the rover: believed
        ap.lat_e7, ap.lon_e7 = latlon_e7(1.0, 0.5)
        moved = wait_until(lambda: (s := comp.state()) and abs(s["x_m"] - 1.0) < 0.02
                           and abs(s["y_m"] - 0.5) < 0.02 and s, 10, "the signed move seen")
        texts = ap.statustexts()
        assert comp.alive(), comp.log()[-3000:]
    assert states
    for s in states:
        assert abs(s["x_m"]) < 0.01 and abs(s["y_m"]) < 0.01, s      # never at (5, 5)
        assert abs(s["yaw_rad"]) < 1e-3, s                           # never turned 1 rad
        assert s["mode"] == "AUTO" and s["armed"] is False, s        # never MANUAL / armed
    assert not any("paused" in t for t in texts), texts
    assert moved["mode"] == "AUTO"
    assert refused(spoofed, before) >= 3 * N_ROUNDS
