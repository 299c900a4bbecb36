"""Helpers for the Zenoh tests: free loopback ports, condition waits, a sample collector."""

import collections
import socket
import threading
import time

import pytest


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (bind 0, read, close)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_until(cond, timeout_s: float = 10.0, what: str = "condition", step_s: float = 0.02):
    """Poll `cond()` until truthy; fail the test with `what` after `timeout_s`."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = cond()
        if value:
            return value
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(step_s)


class Collector:
    """Thread-safe list of (key, payload bytes) received by a subscriber callback."""

    def __init__(self):
        self.lock = threading.Lock()
        self.items = []

    def __call__(self, sample):
        with self.lock:
            self.items.append((str(sample.key_expr), sample.payload.to_bytes()))

    def by_key(self, key):
        with self.lock:
            return [p for k, p in self.items if k == key]


class Proc:
    """A subprocess whose stdout lines are read on a thread; stopped with SIGTERM on exit."""

    def __init__(self, argv, env=None):
        import queue
        import subprocess

        self.lines = queue.Queue()
        self.seen = []
        self.p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                  env=env)
        self.stderr_tail = collections.deque(maxlen=200)
        self._t = threading.Thread(target=self._pump, daemon=True)
        self._t.start()
        self._te = threading.Thread(target=self._pump_err, daemon=True)
        self._te.start()

    def _pump(self):
        for line in self.p.stdout:
            self.lines.put(line.rstrip("\n"))

    def _pump_err(self):   # drained, so a chatty process never blocks on a full pipe
        for line in self.p.stderr:
            self.stderr_tail.append(line.rstrip("\n"))

    def stderr_text(self) -> str:
        """The last 200 lines the process wrote on stderr."""
        return "\n".join(self.stderr_tail)

    def wait_line(self, prefix, timeout_s=20.0):
        """The first stdout line starting with `prefix`; fails the test after `timeout_s`."""
        import queue

        deadline = time.monotonic() + timeout_s
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                pytest.fail(f"no line {prefix!r} within {timeout_s} s; saw {self.seen}, "
                            f"exit code {self.p.poll()}")
            try:
                line = self.lines.get(timeout=min(left, 0.5))
            except queue.Empty:
                continue
            self.seen.append(line)
            if line.startswith(prefix):
                return line

    def stop(self, timeout_s=10.0):
        """SIGTERM, wait (then kill); returns the exit code."""
        import subprocess

        if self.p.poll() is None:
            self.p.terminate()
            try:
                self.p.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.p.kill()
                self.p.wait(timeout_s)
        return self.p.returncode

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
        if self.p.stdout:
            self.p.stdout.close()
        if self.p.stderr:
            self.p.stderr.close()


def rover_planner(*args):
    """argv running the `rover-planner` CLI with this interpreter."""
    import sys

    return [sys.executable, "-m", "rover_planner", *args]


def sim_proc(port, sysid, world, results, speedup=1.0):
    """`rover-planner sim` of `world` on tcp:127.0.0.1:port (wait for its "ready" line)."""
    return Proc(rover_planner("sim", "--world", str(world), "--listen", f"tcp:127.0.0.1:{port}",
                              "--sysid", str(sysid), "--speedup", str(speedup),
                              "--results", str(results)))


def companion_proc(port, *zenoh_args, goal=None):
    """`rover-planner companion` on the sim at tcp:127.0.0.1:port, arming itself."""
    argv = ["companion", "--mavlink", f"tcp:127.0.0.1:{port}", "--auto-arm",
            "--goal-tolerance-m", "0.5", *zenoh_args]
    if goal is not None:
        argv += ["--goal-enu", f"{goal[0]},{goal[1]}"]
    return Proc(rover_planner(*argv))
