"""Start and stop a closed loop: `rover-planner sim` + `rover-planner companion` + a Zenoh observer.

The one place that orchestrates the mock and the companion as real processes; `demo`,
`bench scenarios` and `bench soak` all use it.

- Each child runs `python -m rover_planner ...` with this interpreter, in its own process
  group (so a Ctrl-C in the terminal reaches only us, and stopping a child stops everything
  it started). `Child.stop` sends SIGTERM to the group, waits, then SIGKILLs it.
- The sim listens on `tcp:127.0.0.1:0` and its ready line (`ready tcp:127.0.0.1:PORT sysid 1`)
  names the real port, so there is no free-port race on the MAVLink side. The companion
  listens for Zenoh on a loopback port picked just before it starts; the observer (a Zenoh
  peer in this process) connects to it and collects state, paths, obstacles and events.
- `ClosedLoop` is a context manager: whatever happens inside the `with`, every child is
  stopped and the observer's session closed on the way out.
"""

from __future__ import annotations

import collections
import json
import logging
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

log = logging.getLogger(__name__)

#: companion tolerance: stays inside the bundled worlds' goal.tolerance_m (0.75 m)
DEFAULT_GOAL_TOLERANCE_M = 0.5
#: upload reasons that are not a replan (the route in use is only extended)
NOT_REPLANS = ("extend horizon",)


class ClosedLoopError(RuntimeError):
    """A child process did not start or behave as its contract says; the message says which."""


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (bind 0, read, close)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def rover_planner_argv(*args: str) -> list[str]:
    """argv running the `rover-planner` CLI with this interpreter."""
    return [sys.executable, "-m", "rover_planner", *args]


class Child:
    """A child process in its own process group; stdout lines queued, stderr to a file or a tail.

    `name` labels errors; `stderr_path` (optional) receives the child's stderr.
    """

    def __init__(self, name: str, argv: list[str], stderr_path: Path | None = None):
        self.name = name
        self.argv = argv
        self._lines: collections.deque[str] = collections.deque()
        self._cond = threading.Condition()
        self._stderr_tail: collections.deque[str] = collections.deque(maxlen=60)
        self._stderr_file = open(stderr_path, "w", encoding="utf-8") if stderr_path else None
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.p = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True, env=env,
                                  start_new_session=True)
        self._threads = [threading.Thread(target=self._pump_out, daemon=True),
                         threading.Thread(target=self._pump_err, daemon=True)]
        for t in self._threads:
            t.start()

    @property
    def pid(self) -> int:
        """The child's process id (also its process group id)."""
        return self.p.pid

    def _pump_out(self) -> None:
        for line in self.p.stdout:
            with self._cond:
                self._lines.append(line.rstrip("\n"))
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    def _pump_err(self) -> None:
        for line in self.p.stderr:
            self._stderr_tail.append(line.rstrip("\n"))
            if self._stderr_file is not None:
                self._stderr_file.write(line)
                self._stderr_file.flush()

    def stderr_tail(self, n: int = 20) -> str:
        """The last `n` lines the child wrote on stderr."""
        return "\n".join(list(self._stderr_tail)[-n:])

    def wait_line(self, prefix: str, timeout_s: float) -> str:
        """The first stdout line starting with `prefix`; ClosedLoopError on exit or timeout."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                while self._lines:
                    line = self._lines.popleft()
                    if line.startswith(prefix):
                        return line
                if self.p.poll() is not None and not self._threads[0].is_alive():
                    raise ClosedLoopError(f"{self.name} exited with code {self.p.returncode} "
                                          f"before printing {prefix!r}:\n{self.stderr_tail()}")
                left = deadline - time.monotonic()
                if left <= 0:
                    raise ClosedLoopError(f"{self.name} printed no {prefix!r} line within "
                                          f"{timeout_s:g} s:\n{self.stderr_tail()}")
                self._cond.wait(min(left, 0.2))

    def poll(self) -> int | None:
        """The exit code, or None while running."""
        return self.p.poll()

    def _signal_group(self, sig: int) -> None:
        try:
            os.killpg(self.p.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass

    def stop(self, timeout_s: float = 10.0) -> int:
        """SIGTERM the child's process group, wait up to `timeout_s`, then SIGKILL it.

        Returns the child's exit code (negative: killed by that signal).
        """
        if self.p.poll() is None:
            self._signal_group(signal.SIGTERM)
            try:
                self.p.wait(timeout_s)
            except subprocess.TimeoutExpired:
                log.warning("%s did not stop within %.0f s of SIGTERM: killing it", self.name,
                            timeout_s)
                self._signal_group(signal.SIGKILL)
                self.p.wait(timeout_s)
        else:
            self._signal_group(signal.SIGKILL)  # anything the child left behind in its group
        for t in self._threads:
            t.join(2.0)
        for pipe in (self.p.stdout, self.p.stderr):
            if pipe is not None and not pipe.closed:
                pipe.close()
        if self._stderr_file is not None and not self._stderr_file.closed:
            self._stderr_file.close()
        return self.p.returncode


class Observer:
    """A Zenoh peer subscribed to one rover's `planner/**`, keeping what a picture needs.

    Everything is kept in ENU metres: `driven_m` (rover positions from `planner/state`),
    `paths_m` (each uploaded route), `tracks` ((x_m, y_m, radius_m) of tracked movers per
    `planner/obstacles` sample), `events` (dicts), `cycle_s` (the companion's cycle times)
    and `latest_state`. Callbacks run on Zenoh threads; readers take `snapshot()`.
    """

    def __init__(self, endpoint: str, sysid: int = 1, open_timeout_s: float = 20.0,
                 max_track_samples: int = 4000):
        from companion.zenoh_config import open_session

        self.sysid = int(sysid)
        self._lock = threading.Lock()
        self.latest_state: dict | None = None
        self.driven_m: list[tuple[float, float]] = []
        self.paths_m: list[list[list[float]]] = []
        self.globals_m: list[list[list[float]]] = []
        self.tracks: collections.deque = collections.deque(maxlen=max_track_samples)
        self.events: list[dict] = []
        self.cycle_s: collections.deque = collections.deque(maxlen=20000)
        self._session = open_session("peer", [endpoint], [], timeout_s=open_timeout_s)
        prefix = f"rover/{self.sysid}/planner/"
        self._subs = [self._session.declare_subscriber(prefix + k, cb) for k, cb in (
            ("state", self._on_state), ("path", self._on_path),
            ("obstacles", self._on_obstacles), ("events", self._on_event))]

    @staticmethod
    def _json(sample) -> dict | None:
        try:
            obj = json.loads(sample.payload.to_bytes())
        except (ValueError, UnicodeDecodeError):
            return None
        return obj if isinstance(obj, dict) else None

    def _on_state(self, sample) -> None:
        st = self._json(sample)
        if st is None:
            return
        with self._lock:
            self.latest_state = st
            x, y = st.get("x_m"), st.get("y_m")
            if isinstance(x, (int, float)) and isinstance(y, (int, float)):
                if not self.driven_m or math.hypot(x - self.driven_m[-1][0],
                                                   y - self.driven_m[-1][1]) > 0.02:
                    self.driven_m.append((float(x), float(y)))
            c = st.get("cycle_s")
            if isinstance(c, (int, float)) and math.isfinite(c):
                self.cycle_s.append(float(c))

    def _on_path(self, sample) -> None:
        p = self._json(sample)
        if p is None or not p.get("points"):
            return
        with self._lock:
            if not self.paths_m or self.paths_m[-1] != p["points"]:
                self.paths_m.append(p["points"])
                if p.get("global"):
                    self.globals_m.append(p["global"])

    def _on_obstacles(self, sample) -> None:
        o = self._json(sample)
        if o is None:
            return
        pts = [(float(t["x_m"]), float(t["y_m"]), float(t.get("radius_m", 0.3)))
               for t in o.get("obstacles", []) if "x_m" in t and "y_m" in t]
        with self._lock:
            self.tracks.append(pts)

    def _on_event(self, sample) -> None:
        e = self._json(sample)
        if e is not None:
            with self._lock:
                self.events.append(e)

    def send_goal(self, x_m: float, y_m: float) -> None:
        """Put a goal (ENU m) on `rover/<sysid>/goal`, as any Zenoh client would."""
        self._session.put(f"rover/{self.sysid}/goal",
                          json.dumps({"schema": 1, "x_m": float(x_m), "y_m": float(y_m)}))

    def counters(self) -> dict:
        """The companion's latest counters (from `planner/state`), {} before the first state."""
        with self._lock:
            return dict((self.latest_state or {}).get("counters") or {})

    def replans(self) -> int:
        """Missions uploaded to replace a route in use: every upload after a goal's first one,
        except those that only extend the route's horizon."""
        n, first = 0, True
        with self._lock:
            for e in self.events:
                if e.get("kind") in ("goal", "goal_received"):
                    first = True
                elif e.get("kind") == "mission_uploaded":
                    if not first and e.get("reason") not in NOT_REPLANS:
                        n += 1
                    first = False
        return n

    def event_count(self, kind: str) -> int:
        """How many events of `kind` arrived."""
        with self._lock:
            return sum(1 for e in self.events if e.get("kind") == kind)

    def upload_reasons(self) -> dict[str, int]:
        """How many missions were uploaded for each reason the companion gave."""
        with self._lock:
            reasons = [str(e.get("reason")) for e in self.events
                       if e.get("kind") == "mission_uploaded"]
        out: dict[str, int] = {}
        for r in reasons:
            key = "route moved" if r.startswith("route moved") else r
            out[key] = out.get(key, 0) + 1
        return out

    def snapshot(self) -> dict:
        """Copies of everything collected so far (safe to use while samples keep arriving)."""
        with self._lock:
            return {"state": dict(self.latest_state or {}), "driven_m": list(self.driven_m),
                    "paths_m": list(self.paths_m), "globals_m": list(self.globals_m),
                    "tracks": list(self.tracks), "events": list(self.events),
                    "cycle_s": list(self.cycle_s)}

    def close(self) -> None:
        """Undeclare the subscribers and close the session (idempotent)."""
        if self._session is None:
            return
        for s in self._subs:
            try:
                s.undeclare()
            except Exception:  # closing must not mask the run's own outcome
                log.debug("undeclare failed", exc_info=True)
        try:
            self._session.close()
        except Exception:
            log.debug("session close failed", exc_info=True)
        self._session = None


@dataclass
class LoopSpec:
    """What to run: a world (bundled name or file), sim speed-up and seed, companion flags.

    `goal_m`: the companion's goal (ENU m); None = the world's [goal]; `companion_goal=False`
    starts the companion without a goal (it then waits for goals over Zenoh).
    """

    world: str = "paper-dynamic-20"
    speedup: float = 5.0
    seed: int | None = None
    goal_m: tuple[float, float] | None = None
    companion_goal: bool = True
    goal_tolerance_m: float = DEFAULT_GOAL_TOLERANCE_M
    zenoh: bool = True
    sim_args: tuple[str, ...] = ()
    companion_args: tuple[str, ...] = ()
    ready_timeout_s: float = 60.0


def world_goal_m(world: str) -> tuple[float, float, float] | None:
    """(x_m, y_m, tolerance_m) of a world's [goal], or None when it has none."""
    from sitl_mock.world import load_world

    spec = load_world(world)
    return None if spec.goal is None else (spec.goal.x_m, spec.goal.y_m, spec.goal.tolerance_m)


class ClosedLoop:
    """One sim and one companion as processes, and an observer; see the module docstring.

    `workdir` receives `results.json` (the sim's), `sim.log` and `companion.log`.
    Use as `with ClosedLoop(spec, workdir) as loop: rc = loop.wait(timeout_s)`; then
    `loop.finish()` stops the sim and returns its results (also done on exit).
    """

    def __init__(self, spec: LoopSpec, workdir: Path):
        self.spec = spec
        self.workdir = Path(workdir)
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.results_path = self.workdir / "sim-results.json"
        self.sim: Child | None = None
        self.companion: Child | None = None
        self.observer: Observer | None = None
        self.mavlink: str | None = None
        self.zenoh_endpoint: str | None = None
        self.started_mono: float | None = None
        self.companion_rc: int | None = None
        self.companion_wall_s: float | None = None
        self.sim_results: dict | None = None

    # --- start --------------------------------------------------------------------------
    def start(self) -> "ClosedLoop":
        """Start the sim (wait for its ready line), the companion and the observer."""
        spec = self.spec
        goal = spec.goal_m
        if goal is None and spec.companion_goal:
            wg = world_goal_m(spec.world)
            if wg is None:
                raise ClosedLoopError(f"world {spec.world} has no [goal] and no goal was given")
            goal = wg[:2]
        if self.results_path.exists():
            self.results_path.unlink()
        sim_argv = ["sim", "--world", str(spec.world), "--listen", "tcp:127.0.0.1:0",
                    "--speedup", f"{spec.speedup:g}", "--results", str(self.results_path)]
        if spec.seed is not None:
            sim_argv += ["--seed", str(spec.seed)]
        sim_argv += list(spec.sim_args)
        self.sim = Child("sim", rover_planner_argv(*sim_argv), self.workdir / "sim.log")
        line = self.sim.wait_line("ready ", spec.ready_timeout_s)
        self.mavlink = line.split()[1]            # tcp:127.0.0.1:PORT
        comp_argv = ["companion", "--mavlink", self.mavlink, "--auto-arm",
                     "--goal-tolerance-m", f"{spec.goal_tolerance_m:g}"]
        if spec.companion_goal:
            comp_argv += ["--goal-enu", f"{goal[0]:g},{goal[1]:g}"]
        if spec.zenoh:
            self.zenoh_endpoint = f"tcp/127.0.0.1:{free_port()}"
            comp_argv += ["--zenoh-listen", self.zenoh_endpoint]
        else:
            comp_argv += ["--no-zenoh"]
        comp_argv += list(spec.companion_args)
        self.started_mono = time.monotonic()
        self.companion = Child("companion", rover_planner_argv(*comp_argv),
                               self.workdir / "companion.log")
        if spec.zenoh:
            self._wait_listening(self.zenoh_endpoint, spec.ready_timeout_s)
            self.observer = Observer(self.zenoh_endpoint)
        return self

    def _wait_listening(self, endpoint: str, timeout_s: float) -> None:
        """Wait until the companion's Zenoh listener accepts TCP (so no early sample is lost)."""
        host, port = endpoint.split("/", 1)[1].rsplit(":", 1)
        deadline = time.monotonic() + timeout_s
        while True:
            if self.companion.poll() is not None:
                return    # exited early: wait() reports its exit code
            try:
                with socket.create_connection((host, int(port)), timeout=0.5):
                    return
            except OSError:
                pass
            if time.monotonic() > deadline:
                raise ClosedLoopError(f"companion not listening on {endpoint} within "
                                      f"{timeout_s:g} s:\n{self.companion.stderr_tail()}")
            time.sleep(0.05)

    def __enter__(self) -> "ClosedLoop":
        try:
            return self.start()
        except BaseException:
            self.close()
            raise

    def __exit__(self, *exc) -> None:
        self.close()

    # --- run ----------------------------------------------------------------------------
    def wait(self, timeout_s: float, on_tick=None, tick_s: float = 0.25) -> int | None:
        """Wait for the companion to exit (its code), or None after `timeout_s` wall seconds.

        `on_tick(loop)` is called every `tick_s` while waiting (live progress).
        A sim that dies first is a ClosedLoopError.
        """
        deadline = time.monotonic() + timeout_s
        while True:
            rc = self.companion.poll()
            if rc is not None:
                self.companion_rc = rc
                self.companion_wall_s = time.monotonic() - self.started_mono
                return rc
            if self.sim.poll() is not None:
                raise ClosedLoopError(f"sim exited with code {self.sim.poll()} while the "
                                      f"companion was running:\n{self.sim.stderr_tail()}")
            if time.monotonic() >= deadline:
                return None
            if on_tick is not None:
                on_tick(self)
            try:
                self.companion.p.wait(tick_s)
            except subprocess.TimeoutExpired:
                pass

    def finish(self) -> dict:
        """Stop the companion (if still running) and the sim; the sim's results dict."""
        if self.companion is not None and self.companion.poll() is None:
            self.companion.stop()
            if self.companion_wall_s is None and self.started_mono is not None:
                self.companion_wall_s = time.monotonic() - self.started_mono
        if self.sim is not None:
            self.sim.stop()
        if self.sim_results is None:
            try:
                self.sim_results = json.loads(self.results_path.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise ClosedLoopError(f"no sim results in {self.results_path}: {exc}") from None
        return self.sim_results

    def close(self) -> None:
        """Stop every child and close the observer; safe to call more than once."""
        try:
            if self.companion is not None:
                self.companion.stop()
            if self.sim is not None:
                self.sim.stop()
        finally:
            if self.observer is not None:
                self.observer.close()

    # --- figures ------------------------------------------------------------------------
    def companion_figures(self) -> dict:
        """The companion's figures: exit code, wall time, uploads, failures, replans, cycles."""
        obs = self.observer
        counters = obs.counters() if obs else {}
        cycles = np.asarray(obs.snapshot()["cycle_s"] if obs else [], float)
        return {
            "companion_exit_code": self.companion_rc,
            "wall_time_s": None if self.companion_wall_s is None
            else round(self.companion_wall_s, 3),
            "missions_uploaded": counters.get("uploads"),
            "mission_upload_failures": counters.get("upload_failures"),
            "replans": obs.replans() if obs else None,
            "upload_reasons": obs.upload_reasons() if obs else None,
            "holds": counters.get("holds"),
            "cycle_median_s": round(float(np.median(cycles)), 5) if cycles.size else None,
            "cycle_p95_s": round(float(np.percentile(cycles, 95)), 5) if cycles.size else None,
            "speedup": self.spec.speedup,
            "collisions_by_kind": collision_kinds(self.workdir / "sim.log"),
        }


def warm_up_planner() -> float:
    """Compile (or load from numba's cache) the kernels the companion's planner uses, with
    the default config (`companion.loop.warm_up_planner`), in a child process; wall s. The
    companion does the same before it connects, but compiling there on a cold cache (measured
    on a fresh clone: 33 s) would run while the sim's clock runs; done here first, the
    companion loads them. A child, so that this process never maps LLVM: the companions it
    starts then hand LLVM's code pages back as on a rover (`companion.memory`), which they
    cannot for pages another process maps too."""
    t0 = time.perf_counter()
    code = ("from companion.config import load_config; "
            "from companion.loop import warm_up_planner; warm_up_planner(load_config(None))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if out.returncode != 0:
        tail = (out.stderr.strip().splitlines() or ["no output"])[-1]
        raise RuntimeError(f"planner warm-up failed: {tail}")
    return time.perf_counter() - t0


def collision_kinds(sim_log: Path) -> dict[str, int]:
    """Collisions by what was hit, read from the sim's log lines (`collision N: mover ...` /
    `collision N: static obstacle or border ...`): {"mover": n, "static": n}."""
    out = {"mover": 0, "static": 0}
    try:
        text = Path(sim_log).read_text(encoding="utf-8", errors="replace")
    except OSError:
        return out
    for line in text.splitlines():
        if "collision" in line:
            tail = line.split("collision", 1)[1]
            if ": mover" in tail:
                out["mover"] += 1
            elif ": static" in tail:
                out["static"] += 1
    return out


def rss_bytes(pid: int) -> int | None:
    """Resident set size of process `pid` in bytes (psutil), None when it is gone."""
    import psutil

    try:
        return int(psutil.Process(pid).memory_info().rss)
    except (psutil.NoSuchProcess, psutil.AccessDenied):
        return None
