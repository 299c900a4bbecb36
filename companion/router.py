"""`rover-planner router`: a Zenoh router for a fleet (a zenoh session in router mode).

Rovers and `watch` join it with `--zenoh-mode client --zenoh-connect tcp/127.0.0.1:7447`
(zenoh 1.x routers do not route between peers, so fleet members are clients). A standalone
`zenohd` (e.g. `zenohd -l tcp/127.0.0.1:7447 --no-multicast-scouting`) works in its place;
it is not on PyPI, hence this command. Multicast scouting is off; it listens on loopback
unless `--listen` says otherwise (e.g. `--listen tcp/0.0.0.0:7447` for a fleet on a LAN).
"""

from __future__ import annotations

import logging
import signal
import sys
import threading

import zenoh

from companion.zenoh_config import DEFAULT_ROUTER_ENDPOINT, build_config

log = logging.getLogger(__name__)


def add_arguments(parser) -> None:
    """Arguments of `rover-planner router`."""
    parser.add_argument("--listen", action="append", metavar="EP", default=None,
                        help=f"endpoint to listen on, repeatable "
                             f"(default {DEFAULT_ROUTER_ENDPOINT})")
    parser.add_argument("--connect", action="append", metavar="EP", default=None,
                        help="another router to connect to, repeatable (none by default)")


def run(args) -> int:
    """Run the router until SIGINT/SIGTERM; prints `ready router EP...` once listening."""
    from rover_planner.cli import CliError

    listen = args.listen or [DEFAULT_ROUTER_ENDPOINT]
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set())
                for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        try:
            conf = build_config("router", args.connect or (), listen)
        except ValueError as exc:
            raise CliError(str(exc)) from None
        try:
            session = zenoh.open(conf)
        except zenoh.ZError as exc:
            raise CliError(f"cannot start the router on {' '.join(listen)}: {exc}") from None
        try:
            sys.stdout.write(f"ready router {' '.join(listen)}\n")
            sys.stdout.flush()
            log.info("router %s listening on %s", session.zid(), listen)
            while not stop.wait(0.5):
                pass
        finally:
            session.close()
        log.info("router stopped")
        return 0
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
