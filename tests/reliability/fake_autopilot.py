"""A scriptable MAVLink autopilot for the reliability tests, built on `mini_autopilot`.

`FakeAutopilot` keeps MiniAutopilot's connection, command acks and mission server, and adds
what fault tests need: a parked rover at home whose telemetry (GLOBAL_POSITION_INT, ATTITUDE
at 10 Hz, OBSTACLE_DISTANCE with the 72 readings in `distances_cm`) can be stopped while it
keeps listening; raw bytes injected on the link from its own thread (so they never interleave
with its telemetry); and a timestamped record of everything the companion sends, with each
completed mission upload. Writes go out whole even when the socket buffer is full.

Also here: `run_companion`, the companion process against such an autopilot, with a Zenoh
peer session reading its `planner/state` (counters, pose), always stopped.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import queue
import random
import select
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from mini_autopilot import MiniAutopilot, free_port
from pymavlink.dialects.v20 import ardupilotmega as mavlink

HOME_LAT_E7, HOME_LON_E7, HOME_ALT_MM = -353632620, 1491652370, 584000
KEY = bytes(range(32))


class FakeAutopilot(MiniAutopilot):
    """MiniAutopilot plus switchable telemetry, a lidar, injection and a record of commands.

    `distances_cm`: the 72 OBSTACLE_DISTANCE readings (default: nothing within 12 m).
    `lat_e7`, `lon_e7`: the rover's position (default home). `scan_fields`: extra
    OBSTACLE_DISTANCE fields (time_usec, increment, increment_f, min/max_distance, angle_offset,
    frame) per scan.
    """

    def __init__(self, **kw):
        super().__init__(**kw)
        self.telemetry_on = threading.Event()
        self.telemetry_on.set()
        self.heartbeat_on = threading.Event()
        self.heartbeat_on.set()
        self.distances_cm = [1201] * 72
        self.scan_fields = {}
        self.lat_e7, self.lon_e7 = HOME_LAT_E7, HOME_LON_E7
        self.last_telemetry_mono = None
        self.scan_changes: list = []      # (monotonic s, readings) when a new scan first went out
        self.received: list = []          # (monotonic s, message) from the companion
        self.uploads: list = []           # (monotonic s of MISSION_COUNT, [items]) completed
        self._count_mono = None
        self._inject: queue.Queue = queue.Queue()
        self.injected_frames = 0
        self._lock = threading.Lock()
        self.loss = 0.0                   # probability of dropping each frame, both ways
        self._rng = random.Random(5)
        self.frames_lost = 0
        self._reboot = threading.Event()
        self.reboots: list = []           # monotonic s of each reboot
        self.conn.write = self._lossy_write

    # --- output ------------------------------------------------------------------------
    def _lost(self) -> bool:
        if self.loss > 0 and self._rng.random() < self.loss:
            self.frames_lost += 1
            return True
        return False

    def _lossy_write(self, buf) -> None:
        if not self._lost():
            self._write_all(buf)

    def reboot(self) -> None:
        """Reboot as ArduPilot does: the link drops, time_boot_ms restarts from 0, the mode is
        the initial one (HOLD), disarmed; the stored mission survives (it is in EEPROM)."""
        self._reboot.set()

    def _do_reboot(self) -> None:
        port = self.conn.port
        if port is not None:
            port.close()
            self.conn.port = None
            self.conn.fd = self.conn.listen.fileno()
        self.t0 = time.monotonic()
        self.mode = 4
        self._upload = None
        self.reboots.append(self.t0)
        self._reboot.clear()

    def _write_all(self, buf) -> None:
        port = self.conn.port
        if port is None:
            return
        view = memoryview(bytes(buf))
        deadline = time.monotonic() + 5.0
        while view and time.monotonic() < deadline:
            try:
                n = port.send(view)
                view = view[n:]
            except BlockingIOError:
                select.select([], [port], [], 0.05)
            except OSError:
                return

    def inject(self, frames) -> None:
        """Queue raw byte strings to be written on the link (each one whole), in order."""
        for f in frames:
            self._inject.put(bytes(f))

    def injection_done(self) -> bool:
        """True once every queued frame has been written."""
        return self._inject.empty()

    def send_signed(self, fn_name: str, *args, signed: bool) -> None:
        """Queue one message, signed or not (only meaningful with a signing key)."""
        self._inject.put((fn_name, args, signed))

    def _drain(self, max_frames: int = 400) -> None:
        for _ in range(max_frames):
            try:
                item = self._inject.get_nowait()
            except queue.Empty:
                return
            if isinstance(item, tuple):
                fn_name, args, signed = item
                sg = self.conn.mav.signing
                before = sg.sign_outgoing
                sg.sign_outgoing = signed
                try:
                    getattr(self.conn.mav, fn_name)(*args)
                finally:
                    sg.sign_outgoing = before
            else:
                self._write_all(item)
            self.injected_frames += 1

    def _telemetry(self) -> None:
        m = self.conn.mav
        t = self.boot_ms()
        m.global_position_int_send(t, self.lat_e7, self.lon_e7, HOME_ALT_MM, 0, 0, 0, 0, 9000)
        m.attitude_send(t, 0.0, 0.0, math.pi / 2, 0, 0, 0)
        f = dict(increment=5, min_distance=20, max_distance=1200, increment_f=0.0,
                 angle_offset=0.0, frame=mavlink.MAV_FRAME_BODY_FRD)
        f.update(self.scan_fields)
        m.obstacle_distance_send(f.pop("time_usec", t * 1000),
                                 mavlink.MAV_DISTANCE_SENSOR_LASER, list(self.distances_cm),
                                 f["increment"], f["min_distance"], f["max_distance"],
                                 f["increment_f"], f["angle_offset"], f["frame"])
        self.last_telemetry_mono = time.monotonic()
        if not self.scan_changes or self.scan_changes[-1][1] != tuple(self.distances_cm):
            self.scan_changes.append((self.last_telemetry_mono, tuple(self.distances_cm)))

    def _slow(self) -> None:
        m = self.conn.mav
        m.heartbeat_send(mavlink.MAV_TYPE_GROUND_ROVER, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                         mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, self.mode, 4)
        if self.telemetry_on.is_set():
            m.home_position_send(HOME_LAT_E7, HOME_LON_E7, HOME_ALT_MM, 0, 0, 0, [1, 0, 0, 0],
                                 0, 0, 0)

    def run(self):
        next_fast = next_slow = 0.0
        while not self.stop_flag.is_set():
            now = time.monotonic()
            if self._reboot.is_set():
                self._do_reboot()
            try:
                if self.conn.port is not None:
                    if now >= next_slow and self.heartbeat_on.is_set():
                        next_slow = now + 0.5
                        self._slow()
                    if now >= next_fast and self.telemetry_on.is_set():
                        next_fast = now + 0.1
                        self._telemetry()
                    self._drain()
            except OSError:
                pass
            msg = self.conn.recv_match(blocking=True, timeout=0.005)
            while msg is not None:
                self.handle(msg)
                msg = self.conn.recv_match(blocking=False)

    # --- input -------------------------------------------------------------------------
    def handle(self, msg):
        if self._lost():
            return
        t = msg.get_type()
        now = time.monotonic()
        with self._lock:
            self.received.append((now, msg))
        if t == "MISSION_COUNT" and msg.mission_type == mavlink.MAV_MISSION_TYPE_MISSION:
            self._count_mono = now
        before = self.mission
        super().handle(msg)
        if self.mission is not before:
            with self._lock:
                self.uploads.append((self._count_mono, list(self.mission)))

    def messages(self, msg_type: str, since_mono: float = -math.inf) -> list:
        """(monotonic s, message) of one type received from the companion since a time."""
        with self._lock:
            return [(t, m) for t, m in self.received
                    if m.get_type() == msg_type and t >= since_mono]

    def commands_of(self, command: int, since_mono: float = -math.inf) -> list:
        """(monotonic s, COMMAND_LONG) of one MAV_CMD received since a time."""
        return [(t, m) for t, m in self.messages("COMMAND_LONG", since_mono)
                if m.command == command]

    def mode_commands(self, mode: int, since_mono: float = -math.inf) -> list:
        """Monotonic times of MAV_CMD_DO_SET_MODE to custom mode `mode`."""
        return [t for t, m in self.commands_of(mavlink.MAV_CMD_DO_SET_MODE, since_mono)
                if int(m.param2) == mode]

    def heartbeats(self, since_mono: float = -math.inf) -> int:
        """Companion heartbeats (ONBOARD_CONTROLLER) received since a time."""
        return sum(1 for _t, m in self.messages("HEARTBEAT", since_mono)
                   if m.type == mavlink.MAV_TYPE_ONBOARD_CONTROLLER)

    def statustexts(self) -> list[str]:
        """Texts of the companion's STATUSTEXTs."""
        out = []
        for _t, m in self.messages("STATUSTEXT"):
            text = m.text if isinstance(m.text, str) else m.text.decode("ascii", "replace")
            out.append(text.rstrip("\x00"))
        return out


def wait_until(cond, timeout_s: float, what: str, step_s: float = 0.02):
    """Poll `cond()` until truthy (returned); AssertionError naming `what` after `timeout_s`."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = cond()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(step_s)


class CompanionProc:
    """`rover-planner companion` as a process; `state()` is its latest Zenoh planner/state."""

    def __init__(self, ap: FakeAutopilot, args, zenoh: bool, tmp: Path):
        self.tmp = tmp
        self.err_path = tmp / "companion.err"
        self.zenoh_ep = f"tcp/127.0.0.1:{free_port()}" if zenoh is True else None
        argv = [sys.executable, "-m", "rover_planner", "companion",
                "--mavlink", f"tcp:127.0.0.1:{ap.port}", "--log-level", "INFO", *args]
        if zenoh is True:
            argv += ["--zenoh-listen", self.zenoh_ep]
        elif not zenoh:
            argv += ["--no-zenoh"]
        self._err = open(self.err_path, "w")
        self.p = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=self._err,
                                  env=dict(os.environ, PYTHONUNBUFFERED="1"))
        self.session = None
        self._latest: dict = {}
        self.states: list = []            # (monotonic s, planner/state) as received
        self._lock = threading.Lock()

    def open_zenoh(self, timeout_s: float = 30.0) -> None:
        """Join the companion's Zenoh peer and keep the latest sample of each planner/ key."""
        from companion.zenoh_config import open_session

        self.session = open_session("peer", [self.zenoh_ep], listen=(), timeout_s=timeout_s)

        def on_sample(sample):
            leaf = str(sample.key_expr).split("/planner/", 1)[-1]
            obj = json.loads(sample.payload.to_bytes())
            with self._lock:
                self._latest[leaf] = obj
                if leaf == "state":
                    self.states.append((time.monotonic(), obj))
                    del self.states[:-5000]

        self.session.declare_subscriber("rover/1/planner/**", on_sample)

    def latest(self, leaf: str) -> dict | None:
        """The latest rover/1/planner/<leaf> payload seen (None before the first)."""
        with self._lock:
            return self._latest.get(leaf)

    def put_goal(self, x_m: float, y_m: float) -> None:
        """Send an ENU goal on rover/1/goal."""
        self.session.put("rover/1/goal", json.dumps({"schema": 1, "x_m": x_m, "y_m": y_m}))

    def state(self) -> dict | None:
        """The latest planner/state seen (None before the first)."""
        return self.latest("state")

    def counters(self) -> dict:
        """Counters of the latest planner/state ({} before the first)."""
        st = self.state()
        return dict(st.get("counters", {})) if st else {}

    def log(self) -> str:
        """The companion's stderr so far."""
        return self.err_path.read_text(errors="replace")

    def alive(self) -> bool:
        """True while the process runs."""
        return self.p.poll() is None

    def stop(self) -> None:
        """Close the Zenoh session and stop the process (SIGTERM, then SIGKILL)."""
        if self.session is not None:
            with contextlib.suppress(Exception):
                self.session.close()
            self.session = None
        if self.p.poll() is None:
            self.p.send_signal(signal.SIGTERM)
            try:
                self.p.wait(10)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait(5)
        self._err.close()


@contextlib.contextmanager
def run_companion(ap: FakeAutopilot, *args, zenoh: bool = False):
    """The companion process against `ap` (started here, stopped on exit with `ap` too).

    `zenoh`: False = --no-zenoh; True = listen on a free loopback port and follow its
    planner/ keys; "default" = no zenoh flag at all (the companion's own defaults).
    """
    tmp = Path(tempfile.mkdtemp(prefix="rp-rel-"))
    ap.start()
    comp = None
    try:
        comp = CompanionProc(ap, [str(a) for a in args], zenoh, tmp)
        if zenoh is True:
            comp.open_zenoh()
        yield comp
    finally:
        if comp is not None:
            comp.stop()
        ap.stop()
