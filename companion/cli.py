"""`rover-planner companion`: the companion process beside an autopilot (DESIGN contract).

Exit codes: 0 goal reached (rover left in HOLD), 1 goal unreachable (rover left in HOLD, a
STATUSTEXT says why) or the autopilot could not be reached, 2 bad input (one stderr line).
Without a goal it runs until stopped (a goal may arrive over Zenoh).
"""

from __future__ import annotations

import argparse
import logging
import math
import signal
import sys

log = logging.getLogger(__name__)


def _pair(text: str, what: str) -> tuple[float, float]:
    from rover_planner.cli import CliError

    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        a, b = float(parts[0]), float(parts[1])
    except ValueError:
        raise CliError(f"{what} must be two numbers A,B, got {text!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise CliError(f"{what} must be finite, got {text!r}")
    return a, b


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of `rover-planner companion` (see DESIGN.md)."""
    parser.add_argument("--mavlink", required=True, metavar="CONN",
                        help="pymavlink connection: tcp:H:P, udpin:H:P, udpout:H:P, /dev/ttyX,BAUD")
    goal = parser.add_mutually_exclusive_group()
    goal.add_argument("--goal-enu", metavar="X,Y", help="goal in metres east,north of home")
    goal.add_argument("--goal", metavar="LAT,LON", help="goal latitude,longitude in degrees")
    parser.add_argument("--map", metavar="FILE", help="prior map (any GridMap.load format), laid at home")
    parser.add_argument("--config", metavar="FILE.toml", help="tunables (see companion.config)")
    parser.add_argument("--rate-hz", type=float, default=None, help="replanning rate (default 10)")
    parser.add_argument("--zenoh-connect", action="append", default=[], metavar="EP",
                        help="zenoh endpoint to connect to (repeatable)")
    parser.add_argument("--zenoh-listen", action="append", default=[], metavar="EP",
                        help="zenoh endpoint to listen on (repeatable)")
    parser.add_argument("--no-zenoh", action="store_true", help="no zenoh debug bus")
    parser.add_argument("--zenoh-mode", choices=["peer", "client"], default="peer")
    parser.add_argument("--goal-tolerance-m", type=float, default=None,
                        help="goal reached within this distance (default 0.5)")
    parser.add_argument("--auto-arm", action="store_true", default=None,
                        help="arm the rover when a route is ready")
    parser.add_argument("--signing-key", metavar="HEX",
                        help="MAVLink 2 signing key (64 hex digits); unsigned frames are then rejected")
    parser.add_argument("--log-level", dest="log_level_sub", default=None,
                        choices=["DEBUG", "INFO", "WARNING", "ERROR"], help="logging level")


def _open_bus(args, sysid: int):
    """A ZenohBus when wanted and available, else None (the bus is optional)."""
    if args.no_zenoh:
        return None
    try:
        from companion.bus import ZenohBus
    except ImportError as exc:
        log.warning("zenoh bus unavailable: %s", exc)
        return None
    try:
        return ZenohBus(sysid, mode=args.zenoh_mode, connect=args.zenoh_connect,
                        listen=args.zenoh_listen or None)
    except Exception as exc:  # zenoh failing must never keep the rover from its job
        log.warning("zenoh bus could not open: %s", exc)
        return None


class _Stop(Exception):
    pass


def run(args) -> int:
    """Run the companion; returns the exit code of the contract."""
    from rover_planner.cli import CliError

    from companion.config import ConfigError, load_config
    from companion.link import Link, LinkError, parse_signing_key
    from companion.loop import Companion, GoalSpec

    if args.log_level_sub:
        logging.getLogger().setLevel(args.log_level_sub)
    try:
        cfg = load_config(args.config)
        cfg = cfg.with_overrides(rate_hz=args.rate_hz, goal_tolerance_m=args.goal_tolerance_m,
                                 auto_arm=True if args.auto_arm else None)
    except FileNotFoundError:
        raise CliError(f"--config {args.config}: no such file") from None
    except (ConfigError, TypeError) as exc:
        raise CliError(str(exc)) from None
    goal = None
    if args.goal_enu:
        x, y = _pair(args.goal_enu, "--goal-enu")
        goal = GoalSpec(x_m=x, y_m=y)
    elif args.goal:
        lat, lon = _pair(args.goal, "--goal")
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            raise CliError(f"--goal {args.goal}: latitude/longitude out of range")
        goal = GoalSpec(lat_deg=lat, lon_deg=lon)
    prior = None
    if args.map:
        from planner.errors import MapFormatError
        from planner.grid import GridMap

        try:
            prior = GridMap.load(args.map, unknown="blocked")
        except FileNotFoundError:
            raise CliError(f"--map {args.map}: no such file") from None
        except (MapFormatError, ValueError) as exc:
            raise CliError(f"--map {args.map}: {exc}") from None
        if goal is not None and goal.x_m is not None:
            gx, gy = goal.x_m, goal.y_m
            ox, oy = prior.origin
            if not (ox <= gx < ox + prior.width * prior.resolution
                    and oy <= gy < oy + prior.height * prior.resolution):
                raise CliError(f"--goal-enu {gx:g},{gy:g} lies outside the map {args.map}")
    key = None
    if args.signing_key:
        try:
            key = parse_signing_key(args.signing_key)
        except ValueError as exc:
            raise CliError(str(exc)) from None
    try:
        link = Link(args.mavlink, signing_key=key,
                    heartbeat_period_s=1.0, link_timeout_s=cfg.link.heartbeat_timeout_s)
    except (LinkError, ValueError) as exc:
        msg = str(exc)
        if isinstance(exc, ValueError) or "could not open port" in msg or "No such file" in msg:
            raise CliError(f"--mavlink {args.mavlink}: {msg}") from None
        sys.stderr.write(f"rover-planner companion: {msg}\n")
        return 1

    def on_term(_sig, _frame):
        raise _Stop()

    old = signal.signal(signal.SIGTERM, on_term)
    bus = None
    try:
        try:
            link.wait_autopilot(cfg.link.wait_heartbeat_s)
        except LinkError as exc:
            sys.stderr.write(f"rover-planner companion: {exc}\n")
            return 1
        bus = _open_bus(args, link.target.sysid)
        comp = Companion(cfg, link, goal, prior, bus)
        try:
            rc = comp.run_forever() if goal is None else comp.run()
        except LinkError as exc:
            sys.stderr.write(f"rover-planner companion: {exc}\n")
            return 1
        log.info("exit %d; counters %s", rc, comp.state()["counters"])
        return rc
    except _Stop:
        return 0
    finally:
        signal.signal(signal.SIGTERM, old)
        if bus is not None:
            try:
                bus.close()
            except Exception:
                log.exception("closing the bus")
        link.close()
