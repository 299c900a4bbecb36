"""Zenoh session configuration with this project's safe defaults, and an open with retries.

What eclipse-zenoh 1.10.2 does by default (checked with `zenoh.Config().get_json(...)` and on
the wire): a peer listens on `tcp/[::]:0` (every interface), a router on `tcp/[::]:7447`,
multicast scouting is on (UDP 224.0.0.224:7446) and gossip scouting is on. Here instead:

- multicast scouting is off (nothing announced on the LAN);
- a peer listens on `tcp/127.0.0.1:0` (loopback, any free port) unless `listen` is given;
  a client listens on nothing; a router on `tcp/127.0.0.1:7447` unless `listen` is given;
- gossip stays on (peers that share a connected peer find each other over it; it only
  spreads the locators they listen on, loopback by default);
- a client's `zenoh.open` fails at once when no router answers: `open_session` retries with a
  bounded exponential backoff, logging each failure. After the first connection, zenoh itself
  reconnects a client whose router went away.
"""

from __future__ import annotations

import json
import logging
import time
from typing import Iterable

import zenoh

log = logging.getLogger(__name__)

MODES = ("peer", "client", "router")
DEFAULT_ROUTER_ENDPOINT = "tcp/127.0.0.1:7447"


def config_dict(mode: str = "peer", connect: Iterable[str] = (),
                listen: Iterable[str] | None = None) -> dict:
    """The settings applied on top of zenoh's defaults, as {json5 path: value}.

    `listen=None` means the default for the mode (see the module doc); `()` means none.
    """
    if mode not in MODES:
        raise ValueError(f"zenoh mode must be one of {MODES}, got {mode!r}")
    connect = [str(e) for e in connect]
    if listen is None:
        listen = {"peer": ["tcp/127.0.0.1:0"], "client": [],
                  "router": [DEFAULT_ROUTER_ENDPOINT]}[mode]
    listen = [str(e) for e in listen]
    for ep in connect + listen:
        if "/" not in ep:
            raise ValueError(f"zenoh endpoint {ep!r} is not of the form proto/host:port "
                             f"(e.g. tcp/127.0.0.1:7447)")
    return {
        "mode": mode,
        "scouting/multicast/enabled": False,
        "scouting/gossip/enabled": True,
        "connect/endpoints": connect,
        "listen/endpoints": listen,
    }


def build_config(mode: str = "peer", connect: Iterable[str] = (),
                 listen: Iterable[str] | None = None) -> zenoh.Config:
    """A `zenoh.Config` with `config_dict`'s settings."""
    conf = zenoh.Config()
    for path, value in config_dict(mode, connect, listen).items():
        conf.insert_json5(path, json.dumps(value))
    return conf


def open_session(mode: str = "peer", connect: Iterable[str] = (),
                 listen: Iterable[str] | None = None, *, timeout_s: float = 30.0,
                 first_delay_s: float = 0.1, max_delay_s: float = 2.0,
                 should_stop=None) -> zenoh.Session:
    """Open a zenoh session, retrying with exponential backoff for at most `timeout_s`.

    Each failed attempt is logged (WARNING); the last error is raised as `zenoh.ZError`
    when the time is up or when `should_stop()` turns true.
    """
    connect, listen = list(connect), None if listen is None else list(listen)
    deadline = time.monotonic() + float(timeout_s)
    delay_s = float(first_delay_s)
    attempt = 0
    while True:
        attempt += 1
        try:
            session = zenoh.open(build_config(mode, connect, listen))
        except zenoh.ZError as exc:
            remaining_s = deadline - time.monotonic()
            if remaining_s <= 0 or (should_stop is not None and should_stop()):
                log.error("zenoh open (%s, connect %s) failed after %d attempts: %s",
                          mode, connect, attempt, exc)
                raise
            wait_s = min(delay_s, remaining_s)
            log.warning("zenoh open (%s, connect %s) failed, attempt %d, retrying in %.1f s: %s",
                        mode, connect, attempt, wait_s, exc)
            time.sleep(wait_s)
            delay_s = min(delay_s * 2.0, float(max_delay_s))
            continue
        if attempt > 1:
            log.info("zenoh session open (%s) after %d attempts", mode, attempt)
        return session
