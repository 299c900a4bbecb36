"""Helpers for the deployment tests: a real `rover-planner sim` process on a free port."""

from __future__ import annotations

import os
import selectors
import subprocess
import sys
import time
from pathlib import Path


class Sim:
    """`python -m rover_planner sim --listen tcp:127.0.0.1:0 ARGS...`, ready line read."""

    def __init__(self, args: list[str], tmp_path: Path, timeout_s: float = 30.0):
        self.err_path = tmp_path / f"sim-{time.monotonic_ns()}.err"
        self._err = open(self.err_path, "w")
        env = dict(os.environ, MAVLINK20="1")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "rover_planner", "sim", "--listen", "tcp:127.0.0.1:0", *args],
            stdout=subprocess.PIPE, stderr=self._err, text=True, env=env)
        sel = selectors.DefaultSelector()
        sel.register(self.proc.stdout, selectors.EVENT_READ)
        deadline = time.monotonic() + timeout_s
        line = ""
        while time.monotonic() < deadline and not line:
            if sel.select(timeout=0.2):
                line = self.proc.stdout.readline().strip()
            if self.proc.poll() is not None:
                break
        sel.close()
        if not line.startswith("ready "):
            self.stop()
            raise AssertionError(f"sim not ready: {line!r}; {self.err_path.read_text()[-1500:]}")
        self.address = line.split()[1]          # tcp:127.0.0.1:PORT

    def stop(self) -> int:
        """SIGTERM, then kill; returns the exit code."""
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        if self.proc.stdout:
            self.proc.stdout.close()
        self._err.close()
        return self.proc.returncode


def rover_planner(*args: str, timeout_s: float = 120.0) -> subprocess.CompletedProcess:
    """Run `python -m rover_planner ARGS` to completion (output captured as text)."""
    env = dict(os.environ, MAVLINK20="1")
    return subprocess.run([sys.executable, "-m", "rover_planner", *args], capture_output=True,
                          text=True, timeout=timeout_s, env=env)
