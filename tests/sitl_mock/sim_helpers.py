"""Helpers for the mock's end-to-end tests: a real `python -m sitl_mock` process, pymavlink only."""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path

from pymavlink import mavutil

os.environ.setdefault("MAVLINK20", "1")


class SimProcess:
    """A running mock: its process, its TCP port, and helpers that wait on conditions."""

    def __init__(self, args: list[str], tmp_path: Path):
        self.log_path = tmp_path / f"sim-{time.monotonic_ns()}.log"
        self._log = open(self.log_path, "w")
        cmd = [sys.executable, "-m", "sitl_mock", "--listen", "tcp:127.0.0.1:0", *args]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=self._log, text=True)
        line = self._read_ready(20.0)
        parts = line.split()
        assert parts[0] == "ready" and parts[2] == "sysid", line
        self.address = parts[1]
        self.port = int(self.address.rsplit(":", 1)[1])
        self.sysid = int(parts[3])
        self.conns: list = []

    def _read_ready(self, timeout_s: float) -> str:
        import selectors

        sel = selectors.DefaultSelector()
        sel.register(self.proc.stdout, selectors.EVENT_READ)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if sel.select(timeout=0.2):
                line = self.proc.stdout.readline()
                if line:
                    return line.strip()
            if self.proc.poll() is not None:
                break
        self.stop()
        raise AssertionError(f"no ready line; stderr: {self.log_path.read_text()[-2000:]}")

    def connect(self, source_system: int = 255, source_component: int = 190):
        """A pymavlink connection to the mock's TCP port that has seen a HEARTBEAT."""
        conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{self.port}",
                                          source_system=source_system,
                                          source_component=source_component, autoreconnect=False)
        self.conns.append(conn)
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=10)
        assert hb is not None, "no HEARTBEAT within 10 s"
        conn.target_system, conn.target_component = self.sysid, 1
        return conn

    def stop(self, sig=None) -> int:
        """Stop the process (SIGTERM, then kill) and return its exit code."""
        for c in self.conns:
            try:
                c.close()
            except OSError:
                pass
        self.conns.clear()
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        if self.proc.stdout:
            self.proc.stdout.close()
        self._log.close()
        return self.proc.returncode


def wait_for(conn, predicate, timeout_s: float, what: str, types=None):
    """Receive until predicate(msg) holds; fail saying what was awaited and what was seen last."""
    deadline = time.monotonic() + timeout_s
    last = None
    while time.monotonic() < deadline:
        msg = conn.recv_match(type=types, blocking=True, timeout=min(0.5, deadline - time.monotonic()))
        if msg is None:
            continue
        if msg.get_type() == "BAD_DATA":
            continue
        last = msg
        if predicate(msg):
            return msg
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}; last seen: {last}")


def command(conn, cmd: int, *params: float, target_component: int = 1, timeout_s: float = 5.0):
    """Send COMMAND_LONG and return its COMMAND_ACK result."""
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(conn.target_system, target_component, cmd, 0, *p)
    ack = wait_for(conn, lambda m: m.command == cmd, timeout_s, f"COMMAND_ACK for {cmd}",
                   types="COMMAND_ACK")
    return ack.result


def set_mode(conn, mode: int) -> int:
    """MAV_CMD_DO_SET_MODE with custom mode `mode`, as MAVProxy and MAVSDK do; returns the result."""
    return command(conn, mavutil.mavlink.MAV_CMD_DO_SET_MODE,
                   mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, mode)


def upload_mission(conn, items_xy: list[tuple[float, float]], home, timeout_s: float = 20.0,
                   seq0_home: bool = True) -> int:
    """Upload a waypoint mission (item 0 = home) through the MISSION_*_INT protocol; ACK type."""
    from sitl_mock.geodesy import enu_to_int

    m = mavutil.mavlink
    pts = [(0.0, 0.0)] + list(items_xy) if seq0_home else list(items_xy)
    wire = [enu_to_int(x, y, home) for x, y in pts]
    conn.mav.mission_count_send(conn.target_system, 1, len(wire), m.MAV_MISSION_TYPE_MISSION)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        msg = conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"],
                              blocking=True, timeout=1.0)
        if msg is None:
            continue
        if msg.get_type() == "MISSION_ACK":
            return msg.type
        lat, lon = wire[msg.seq]
        conn.mav.mission_item_int_send(conn.target_system, 1, msg.seq,
                                       m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, m.MAV_CMD_NAV_WAYPOINT,
                                       0, 1, 0, 0, 0, 0, lat, lon, 0.0, m.MAV_MISSION_TYPE_MISSION)
    raise AssertionError("mission upload timed out")


def enu_of(msg, home) -> tuple[float, float]:
    """GLOBAL_POSITION_INT -> ENU metres."""
    from sitl_mock.geodesy import int_to_enu

    return int_to_enu(msg.lat, msg.lon, home)


def dist(a, b) -> float:
    """Euclidean distance of two (x, y) points."""
    return math.hypot(a[0] - b[0], a[1] - b[1])
