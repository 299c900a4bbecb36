"""`rover-planner companion --check` against a real `rover-planner sim` process."""

import pytest
from deploy_helpers import rover_planner

from companion.health import firmware_text

pytestmark = pytest.mark.e2e


def _check(address: str, *extra: str):
    done = rover_planner("companion", "--mavlink", address, "--check", "--check-listen-s", "2",
                         *extra, timeout_s=90)
    return done.returncode, done.stdout, done.stderr


def test_check_passes_against_the_mock(start_sim):
    sim = start_sim("--world", "fenced")
    rc, out, err = _check(sim.address)
    assert rc == 0, out + err
    lines = out.splitlines()
    assert lines[-1].startswith("OK"), out
    assert "MAV_TYPE_GROUND_ROVER, MAV_AUTOPILOT_ARDUPILOTMEGA" in out
    assert "ArduPilot 4.5.7 official" in out and "MISSION_INT" in out
    stream = {ln.split()[0]: ln for ln in lines if ln.startswith("    ")}
    for name in ("GLOBAL_POSITION_INT", "ATTITUDE", "OBSTACLE_DISTANCE"):
        hz = float(stream[name].split(" msgs, ")[1].split()[0])
        assert 7.0 <= hz <= 13.0, stream[name]          # asked for 10 Hz of autopilot time
    assert "72 sectors of 5 deg, 20-1200 cm" in out
    assert "home        -35.3632620 149.1652370 584.0 m" in out
    assert "fence       1 inclusion polygon" in out      # the fenced world has one
    assert "WP_RADIUS = 0.3" in out and "FENCE_ENABLE = 1" in out


def test_check_without_obstacle_distance_fails_naming_it(start_sim):
    sim = start_sim("--world", "open-field", "--no-obstacle-distance")
    rc, out, err = _check(sim.address)
    assert rc == 1, out + err
    last = out.splitlines()[-1]
    assert last.startswith("MISSING: OBSTACLE_DISTANCE (never arrived")
    assert "GLOBAL_POSITION_INT" not in last           # the rest is there


def test_check_without_autopilot_fails_naming_the_heartbeat(tmp_path):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[link]\nwait_heartbeat_s = 1.0\n")
    rc, out, _err = _check("udpin:127.0.0.1:0", "--config", str(cfg))
    assert rc == 1
    assert out.splitlines()[-1].startswith("MISSING: autopilot heartbeat")


def test_firmware_version_unpacks_as_ardupilot_packs_it():
    assert firmware_text((4 << 24) | (5 << 16) | (7 << 8) | 255) == "4.5.7 official"
    assert firmware_text((4 << 24) | (6 << 16) | (0 << 8) | 128) == "4.6.0 beta"
