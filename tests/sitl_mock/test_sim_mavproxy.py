"""A standard ground station against the mock: MAVProxy loads and lists a mission, changes mode.

MAVProxy 1.8.75 is driven through its stdin (its shell reads commands from a pipe); each command
is sent once the previous one shows its effect, seen from the mock's second TCP port with
pymavlink. (`--non-interactive` would stop MAVProxy reading stdin, and `--cmd` runs before the
vehicle is detected, when `wp load` is lost.)
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil
from sim_helpers import wait_for

from sitl_mock.geodesy import enu_to_int, int_to_enu
from sitl_mock.world import load_world

pytestmark = [pytest.mark.e2e, pytest.mark.slow]
MAVPROXY = shutil.which("mavproxy.py") or shutil.which("mavproxy.py",
                                                       path=str(Path(sys.executable).parent))


class MavproxyShell:
    """mavproxy.py with its stdin as a command pipe and its output collected."""

    def __init__(self, port: int, state_dir):
        self.proc = subprocess.Popen(
            [MAVPROXY, "--master", f"tcp:127.0.0.1:{port}", "--state-basedir", str(state_dir),
             "--default-modules", "wp,mode,arm,param,cmdlong,misc"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            cwd=state_dir)
        self.out: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.out.append(line)

    def text(self) -> str:
        return "".join(self.out)

    def wait_output(self, needle: str, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if needle in self.text():
                return
            time.sleep(0.05)
        raise AssertionError(f"MAVProxy never printed {needle!r}; output:\n{self.text()[-3000:]}")

    def send(self, line: str) -> None:
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def stop(self) -> None:
        if self.proc.poll() is None:
            try:
                self.send("exit")
                self.proc.wait(timeout=5)
            except (OSError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait(timeout=10)
        self._reader.join(timeout=5)
        for pipe in (self.proc.stdin, self.proc.stdout):
            try:
                pipe.close()
            except OSError:
                pass


@pytest.mark.skipif(MAVPROXY is None, reason="mavproxy.py is not installed (pip install mavproxy)")
def test_mavproxy_loads_lists_a_mission_and_changes_mode(start_sim, tmp_path):
    from test_sim_e2e import _free_port

    observer_port = _free_port()
    sim = start_sim("--world", "open-field", "--speedup", "2",
                    "--listen", f"tcp:127.0.0.1:{observer_port}")
    home = load_world("open-field").home
    pts = [(0.0, 0.0), (4.0, 3.0), (8.0, 3.0), (8.0, 9.0)]
    lines = ["QGC WPL 110"]
    for seq, (x, y) in enumerate(pts):
        lat, lon = enu_to_int(x, y, home)
        frame = 0 if seq == 0 else 3
        lines.append("\t".join(str(v) for v in (seq, int(seq == 0), frame, 16, 0, 0, 0, 0,
                                                 f"{lat / 1e7:.7f}", f"{lon / 1e7:.7f}",
                                                 584.0 if seq == 0 else 0.0, 1)))
    wpl = tmp_path / "mission.txt"
    wpl.write_text("\n".join(lines) + "\n")
    obs = mavutil.mavlink_connection(f"tcp:127.0.0.1:{observer_port}", source_system=254,
                                     autoreconnect=False)
    sim.conns.append(obs)
    assert obs.recv_match(type="HEARTBEAT", blocking=True, timeout=10) is not None
    mp = MavproxyShell(sim.port, tmp_path)
    try:
        mp.wait_output("online system 1", 30)
        mp.send(f"wp load {wpl}")
        mp.wait_output("TYPE_MISSION: ACCEPTED", 30)
        # the mock now holds the mission MAVProxy sent
        obs.mav.mission_request_list_send(sim.sysid, 1, 0)
        assert wait_for(obs, lambda x: True, 5, "count", types="MISSION_COUNT").count == 4
        obs.mav.mission_request_int_send(sim.sysid, 1, 3, 0)
        item = wait_for(obs, lambda x: x.seq == 3, 5, "item 3", types="MISSION_ITEM_INT")
        x, y = int_to_enu(item.x, item.y, home)
        assert abs(x - 8.0) < 0.05 and abs(y - 9.0) < 0.05
        mp.send("wp list")
        mp.wait_output("Saved 4 waypoints", 30)
        mp.send("mode HOLD")
        wait_for(obs, lambda x: x.custom_mode == 4, 15, "HOLD set by MAVProxy", types="HEARTBEAT")
        mp.send("arm throttle")
        wait_for(obs, lambda x: x.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 15,
                 "armed by MAVProxy", types="HEARTBEAT")
        mp.send("mode AUTO")
        wait_for(obs, lambda x: x.custom_mode == 10, 15, "AUTO set by MAVProxy", types="HEARTBEAT")
        wait_for(obs, lambda x: x.seq == 1, 30, "waypoint 1 reached", types="MISSION_ITEM_REACHED")
        mp.wait_output("Reached waypoint #1", 15)
    finally:
        mp.stop()
