"""Fixtures of the deployment tests (helpers in deploy_helpers.py)."""

import pytest
from deploy_helpers import Sim


@pytest.fixture
def start_sim(tmp_path):
    """Factory: `start_sim("--world", "fenced", ...)` -> Sim; every one is stopped at teardown."""
    started: list[Sim] = []

    def _start(*args: str) -> Sim:
        sim = Sim(list(args), tmp_path)
        started.append(sim)
        return sim

    yield _start
    for sim in started:
        sim.stop()
