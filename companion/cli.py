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
    parser.add_argument("--mavlink", metavar="CONN",
                        help="pymavlink connection: tcp:H:P, udpin:H:P, udpout:H:P, /dev/ttyX,BAUD "
                             "(required here or as [run] mavlink in --config)")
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
    parser.add_argument("--zenoh-mode", choices=["peer", "client"], default=None,
                        help="zenoh session mode (default peer)")
    parser.add_argument("--goal-tolerance-m", type=float, default=None,
                        help="goal reached within this distance (default 0.5)")
    parser.add_argument("--auto-arm", action="store_true", default=None,
                        help="arm the rover when a route is ready")
    parser.add_argument("--signing-key", metavar="HEX",
                        help="MAVLink 2 signing key (64 hex digits); unsigned frames are then rejected")
    parser.add_argument("--log-level", dest="log_level_sub", default=None,
                        choices=["DEBUG", "INFO", "WARNING", "ERROR"], help="logging level")
    parser.add_argument("--check", action="store_true",
                        help="report what the autopilot provides and exit: 0 when everything the "
                             "companion needs is there, 1 otherwise (names what is missing)")
    parser.add_argument("--check-listen-s", type=float, default=None, metavar="S",
                        help="--check: wall seconds spent counting streams (default 3)")
    parser.add_argument("--log-file", metavar="PATH",
                        help="rotating log file: one line per event, plus warnings")
    parser.add_argument("--record", metavar="FILE",
                        help="JSON-lines flight record (pose, route, obstacles at 1 Hz)")
    parser.add_argument("--save-missions", metavar="DIR",
                        help="save every uploaded mission as a QGC WPL 110 file in DIR")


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


def _skip_mavlink1_all_dialect() -> None:
    """Keep `pymavlink.mavutil` from importing the MAVLink 1 "all" dialect (about 6 MB).

    mavutil imports it unconditionally, only as a packaging aid, inside a try/except so that
    installs without it work; the companion speaks MAVLink 2 with ardupilotmega only. A None
    entry in `sys.modules` makes that one import fail the way a missing module does. Done in
    this process only (not on `import companion`), before anything imports mavutil.
    """
    name = "pymavlink.dialects.v10.all"
    if "pymavlink.mavutil" not in sys.modules:
        sys.modules.setdefault(name, None)


def _merge_run_settings(args, rs) -> None:
    """Fill flags not given on the command line from the config file's [run] table."""
    from rover_planner.cli import CliError

    from companion.run_config import read_signing_key_file

    for name in ("mavlink", "map", "log_file", "record", "save_missions"):
        if getattr(args, name) is None:
            setattr(args, name, getattr(rs, name))
    if args.mavlink is None:
        raise CliError("--mavlink CONN is required (or mavlink = \"CONN\" in the --config "
                       "file's [run] table)")
    if rs.zenoh is False:
        args.no_zenoh = True
    args.zenoh_mode = args.zenoh_mode or rs.zenoh_mode or "peer"
    args.zenoh_connect = args.zenoh_connect or list(rs.zenoh_connect)
    args.zenoh_listen = args.zenoh_listen or list(rs.zenoh_listen)
    if args.auto_arm is None and rs.auto_arm:
        args.auto_arm = True
    if args.log_level_sub is None:
        args.log_level_sub = rs.log_level
    if args.signing_key is None and rs.signing_key_file:
        try:
            args.signing_key = read_signing_key_file(rs.signing_key_file)
        except (OSError, UnicodeDecodeError) as exc:
            raise CliError(f"[run] signing_key_file {rs.signing_key_file}: "
                           f"{getattr(exc, 'strerror', None) or exc}") from None


def _check(args, cfg, key) -> int:
    """`--check`: print the health report; 0 when all the companion needs is there, else 1."""
    from companion.health import DEFAULT_LISTEN_S, run_check

    listen_s = DEFAULT_LISTEN_S if args.check_listen_s is None else args.check_listen_s
    if not (math.isfinite(listen_s) and 0.5 <= listen_s <= 600):
        from rover_planner.cli import CliError

        raise CliError(f"--check-listen-s must be within [0.5, 600], got {listen_s:g}")
    rep = run_check(args.mavlink, cfg, signing_key=key, listen_s=listen_s)
    sys.stdout.write("\n".join(rep.lines()) + "\n")
    sys.stdout.flush()
    return 0 if rep.ok else 1


def _open_outputs(args):
    """(log handler, MissionSaver, FlightRecorder) for --log-file, --save-missions, --record
    (None where not asked); a path that cannot be written is bad input (CliError)."""
    from rover_planner.cli import CliError

    handler = saver = recorder = None
    flag = ""
    try:
        if args.log_file:
            from companion.logfile import setup_log_file

            flag = f"--log-file {args.log_file}"
            handler = setup_log_file(args.log_file)
        if args.save_missions:
            from pathlib import Path

            from companion.mission_files import MissionSaver

            flag = f"--save-missions {args.save_missions}"
            Path(args.save_missions).mkdir(parents=True, exist_ok=True)
            saver = MissionSaver(args.save_missions)
        if args.record:
            from companion.record import FlightRecorder

            flag = f"--record {args.record}"
            recorder = FlightRecorder(args.record)
    except OSError as exc:
        raise CliError(f"{flag}: {exc.strerror or exc}") from None
    return handler, saver, recorder


def _attach_outputs(comp, saver, recorder) -> None:
    """Hook the event log, the mission saver and the flight recorder into the loop."""
    from companion.logfile import log_event

    comp.on_event.append(lambda kind, fields: log_event(kind, **fields))
    if saver is not None:
        def save(kind, _fields):
            if kind == "mission_uploaded" and comp.last_items is not None:
                path = saver.save(comp.last_items)
                log_event("mission_saved", path=str(path))

        comp.on_event.append(save)
    if recorder is not None:
        comp.on_event.append(lambda kind, fields: recorder.event(comp, kind, fields))
        comp.on_cycle.append(lambda: recorder.sample(comp))


def run(args) -> int:
    """Run the companion; returns the exit code of the contract."""
    from rover_planner.cli import CliError

    _skip_mavlink1_all_dialect()
    from companion.config import ConfigError
    from companion.run_config import load_companion_file
    from companion.link import Link, LinkError, parse_signing_key
    from companion.loop import Companion, GoalSpec

    try:
        cfg, run_file = load_companion_file(args.config)
        _merge_run_settings(args, run_file)
        cfg = cfg.with_overrides(rate_hz=args.rate_hz, goal_tolerance_m=args.goal_tolerance_m,
                                 auto_arm=True if args.auto_arm else None)
    except FileNotFoundError:
        raise CliError(f"--config {args.config}: no such file") from None
    except (ConfigError, TypeError) as exc:
        raise CliError(str(exc)) from None
    if args.log_level_sub:
        logging.getLogger().setLevel(args.log_level_sub)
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
    if args.check:
        return _check(args, cfg, key)
    log_handler, saver, recorder = _open_outputs(args)
    from companion.loop import warm_up_in_background

    planner_ready = warm_up_in_background(cfg)   # kernels load while the link connects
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
    comp = None
    try:
        try:
            link.wait_autopilot(cfg.link.wait_heartbeat_s)
        except LinkError as exc:
            sys.stderr.write(f"rover-planner companion: {exc}\n")
            return 1
        from companion.logfile import log_event

        log_event("connected", conn=args.mavlink, sysid=link.target.sysid,
                  compid=link.target.compid)
        bus = _open_bus(args, link.target.sysid)
        comp = Companion(cfg, link, goal, prior, bus, planner_ready=planner_ready)
        _attach_outputs(comp, saver, recorder)
        try:
            rc = comp.run_forever() if goal is None else comp.run()
        except LinkError as exc:
            sys.stderr.write(f"rover-planner companion: {exc}\n")
            return 1
        log.info("exit %d; counters %s", rc, comp.state()["counters"])
        log_event("exit", code=rc)
        return rc
    except _Stop:
        return 0
    finally:
        signal.signal(signal.SIGTERM, old)
        if recorder is not None:
            recorder.close(comp)
        if log_handler is not None:
            from companion.logfile import close_log_file

            close_log_file(log_handler)
        if bus is not None:
            try:
                bus.close()
            except Exception:
                log.exception("closing the bus")
        link.close()
