"""Run `rover-planner sim` and `rover-planner companion` as separate processes on loopback.

Used by the e2e tests and by `bench companion`. Free ports come from the sim itself
(`--listen tcp:127.0.0.1:0`, its ready line names the port). Every wait has a timeout and
both processes are always stopped.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

RP = [sys.executable, "-m", "rover_planner"]
WORLDS = Path(__file__).resolve().parents[2] / "sitl_mock" / "worlds"


@dataclass
class Outcome:
    rc: int | None
    results: dict
    companion_log: str
    sim_log: str


def _wait_ready(proc: subprocess.Popen, timeout_s: float) -> str:
    deadline = time.monotonic() + timeout_s
    line = ""
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            if proc.poll() is not None:
                break
            continue
        m = re.search(r"ready (tcp:\S+)", line)
        if m:
            return m.group(1)
    raise AssertionError(f"sim not ready within {timeout_s} s (last line {line!r})")


def _stop(proc: subprocess.Popen, timeout_s: float = 10.0) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(5)


def world_goal(world: str) -> tuple[float, float]:
    """The [goal] of a bundled world file."""
    import tomllib

    data = tomllib.loads((WORLDS / f"{world}.toml").read_text())
    return float(data["goal"]["x_m"]), float(data["goal"]["y_m"])


def run_closed_loop(world: str, *, use_map: bool = False, speedup: float = 4.0,
                    sim_args=(), companion_args=(), timeout_s: float = 150.0,
                    goal=None, during=None) -> Outcome:
    """Sim + companion until the companion exits (or `timeout_s` wall seconds pass)."""
    tmp = Path(tempfile.mkdtemp(prefix="rp-e2e-"))
    results = tmp / "results.json"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    sim_err = open(tmp / "sim.err", "w")
    comp_err = tmp / "companion.err"
    comp_err_f = open(comp_err, "w")
    sim = subprocess.Popen(
        RP + ["sim", "--world", world, "--listen", "tcp:127.0.0.1:0", "--speedup", str(speedup),
              "--results", str(results), "--duration-s", str(timeout_s * speedup * 2),
              *map(str, sim_args)],
        stdout=subprocess.PIPE, stderr=sim_err, text=True, env=env)
    comp = None
    try:
        conn = _wait_ready(sim, 60.0)
        gx, gy = goal if goal is not None else world_goal(world)
        args = ["companion", "--mavlink", conn, "--goal-enu", f"{gx},{gy}", "--no-zenoh",
                "--auto-arm", "--log-level", os.environ.get("RP_E2E_LOG_LEVEL", "INFO")]
        if use_map:
            args += ["--map", str(WORLDS / f"{world}.toml")]
        comp = subprocess.Popen(RP + args + list(map(str, companion_args)),
                                stdout=subprocess.DEVNULL, stderr=comp_err_f, env=env)
        if during is not None:
            during(comp, tmp)
        try:
            rc = comp.wait(timeout_s)
        except subprocess.TimeoutExpired:
            rc = None
    finally:
        if comp is not None:
            _stop(comp)
        _stop(sim)
        sim.stdout.close()
        sim_err.close()
        comp_err_f.close()
    res = json.loads(results.read_text()) if results.exists() else {}
    return Outcome(rc, res, comp_err.read_text(), (tmp / "sim.err").read_text())
