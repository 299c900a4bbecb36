"""Helpers for the Zenoh tests: free loopback ports, condition waits, a sample collector."""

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
