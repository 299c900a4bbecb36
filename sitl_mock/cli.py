"""`rover-planner sim` (and `python -m sitl_mock`): run the mock autopilot.

Flags follow DESIGN ("`rover-planner sim`"); two more: `--mission FILE` (a QGC WPL 110 mission
stored at boot) and `--no-obstacle-distance` (no lidar, no OBSTACLE_DISTANCE). Bad input is
one line on stderr and exit 2. The ready line (`ready tcp:127.0.0.1:5760 sysid 1`) names the
first link with its real port (so `--listen tcp:127.0.0.1:0` is safe for scripts).
"""

from __future__ import annotations

import argparse
import logging
import math
import signal
import sys
from pathlib import Path

from sitl_mock.endpoint import EndpointError, open_links
from sitl_mock.faults import Faults
from sitl_mock.results import write_results
from sitl_mock.sim import Simulation, read_wpl
from sitl_mock.world import WorldError, list_worlds, load_world

log = logging.getLogger(__name__)
DEFAULT_LISTEN = "tcp:127.0.0.1:5760"


class SimInputError(ValueError):
    """Bad command-line input for the mock; printed as one line, exit 2."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Declare the `sim` flags on `parser`."""
    parser.add_argument("--world", default="open-field",
                        help="bundled world name or a world .toml file (default open-field)")
    parser.add_argument("--list-worlds", action="store_true", help="list bundled worlds and exit")
    parser.add_argument("--listen", action="append", metavar="tcp:HOST:PORT",
                        help="MAVLink server link, repeatable (default tcp:127.0.0.1:5760; "
                             "port 0 picks a free port; udp:HOST:PORT listens on UDP)")
    parser.add_argument("--out", action="append", default=[], metavar="udp:HOST:PORT",
                        help="also stream to a UDP ground station and accept its replies "
                             "(repeatable), e.g. udp:127.0.0.1:14550 for QGroundControl")
    parser.add_argument("--sysid", type=int, default=1, help="MAVLink system id (default 1)")
    parser.add_argument("--speedup", type=float, default=1.0,
                        help="sim seconds per wall second (default 1.0)")
    parser.add_argument("--seed", type=int, default=None,
                        help="seed for random movers (overrides the world's) and for faults")
    parser.add_argument("--duration-s", type=float, default=None,
                        help="stop after this much sim time")
    parser.add_argument("--stop-when-reached", action="store_true",
                        help="stop once the rover is within the world's goal tolerance")
    parser.add_argument("--results", type=Path, default=None, metavar="FILE",
                        help="write the results JSON here at exit (also on SIGINT/SIGTERM)")
    parser.add_argument("--loss", type=float, default=0.0,
                        help="probability of losing each MAVLink frame, both directions")
    parser.add_argument("--latency-ms", type=float, default=0.0,
                        help="one-way link latency in sim milliseconds, each direction")
    parser.add_argument("--reboot-at-s", type=float, default=None,
                        help="reboot the autopilot at this sim time (links drop, arming lost)")
    parser.add_argument("--lidar-dropout", type=float, default=0.0,
                        help="probability that an OBSTACLE_DISTANCE sector reads 'no data'")
    parser.add_argument("--mission", type=Path, default=None, metavar="FILE",
                        help="QGC WPL 110 mission stored at boot")
    parser.add_argument("--no-obstacle-distance", action="store_true",
                        help="switch the simulated lidar and OBSTACLE_DISTANCE off")


def _check(args: argparse.Namespace) -> Faults:
    if not 1 <= args.sysid <= 255:
        raise SimInputError(f"--sysid must be 1..255, got {args.sysid}")
    if not (math.isfinite(args.speedup) and args.speedup > 0):
        raise SimInputError(f"--speedup must be > 0, got {args.speedup}")
    if args.duration_s is not None and not args.duration_s > 0:
        raise SimInputError(f"--duration-s must be > 0, got {args.duration_s}")
    try:
        return Faults(loss=args.loss, latency_ms=args.latency_ms, reboot_at_s=args.reboot_at_s,
                      lidar_dropout=args.lidar_dropout)
    except ValueError as exc:
        raise SimInputError(str(exc).replace("_", "-", 1)) from None


def run(args: argparse.Namespace) -> int:
    """Run the mock until stopped; returns the exit code (2 on bad input)."""
    if args.list_worlds:
        for name in list_worlds():
            print(name)
        return 0
    try:
        faults = _check(args)
        spec = load_world(args.world)
        mission = read_wpl(args.mission) if args.mission else None
        links = open_links(args.listen or [DEFAULT_LISTEN], args.out, args.sysid)
    except (SimInputError, WorldError, EndpointError, ValueError, OSError) as exc:
        sys.stderr.write(f"rover-planner sim: error: {exc}\n")
        return 2
    stop = {"flag": False}

    def _on_signal(signum, _frame):
        stop["flag"] = True

    old = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    sim = None
    try:
        sim = Simulation(spec, links, sysid=args.sysid, speedup=args.speedup, seed=args.seed,
                         faults=faults, duration_s=args.duration_s,
                         stop_when_reached=args.stop_when_reached,
                         obstacle_distance=not args.no_obstacle_distance, mission=mission)

        def _ready():
            sys.stdout.write(f"ready {links[0].address} sysid {args.sysid}\n")
            sys.stdout.flush()

        sim.run(lambda: stop["flag"], on_ready=_ready)
    except (WorldError, ValueError) as exc:
        if sim is None:
            sys.stderr.write(f"rover-planner sim: error: {exc}\n")
            return 2
        raise
    finally:
        if sim is not None and args.results is not None:
            write_results(args.results, sim.results())
        for s, handler in old.items():
            signal.signal(s, handler)
        for link in links:
            link.close()
    if sim is not None:
        log.info("sim done: %s sim s, clock slipped %.2f s", round(sim.clock.now_s, 2),
                 sim.clock.slipped_s)
    return 0


def main(argv: list[str] | None = None) -> int:
    """`python -m sitl_mock`: the same flags as `rover-planner sim`."""
    parser = argparse.ArgumentParser(prog="python -m sitl_mock",
                                     description="the bundled mock rover autopilot (MAVLink)")
    parser.add_argument("--log-level", default="WARNING",
                        choices=["DEBUG", "INFO", "WARNING", "ERROR"])
    add_arguments(parser)
    args = parser.parse_args(argv)
    logging.basicConfig(level=args.log_level, stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    return run(args)
