"""Fixtures for the Zenoh tests: loopback endpoints, sessions always closed."""

import pytest

from companion.zenoh_config import open_session
from zenoh_helpers import free_port


@pytest.fixture
def endpoint():
    """A fresh loopback endpoint tcp/127.0.0.1:<free port>."""
    return f"tcp/127.0.0.1:{free_port()}"


@pytest.fixture
def peer_factory():
    """Open peer sessions that are closed at teardown: factory(connect=(), listen=None)."""
    sessions = []

    def make(mode="peer", connect=(), listen=None):
        s = open_session(mode, connect, listen, timeout_s=10.0)
        sessions.append(s)
        return s

    yield make
    for s in sessions:
        s.close()
