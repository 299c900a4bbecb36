"""Fixtures that run a real `python -m sitl_mock` process (helpers in sim_helpers.py)."""

import pytest
from sim_helpers import SimProcess


@pytest.fixture
def start_sim(tmp_path):
    """Factory: `start_sim("--world", "maze", ...)` -> SimProcess; all are stopped at teardown."""
    started: list[SimProcess] = []

    def _start(*args: str) -> SimProcess:
        sim = SimProcess(list(args), tmp_path)
        started.append(sim)
        return sim

    yield _start
    for sim in started:
        sim.stop()
