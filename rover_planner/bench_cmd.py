"""`rover-planner bench SUITE`: dispatches to `rover_planner.bench_<suite>.run(args)`.

One parser carries every suite's flags (each suite reads the ones it uses).
"""

from __future__ import annotations

import argparse
import importlib
import signal

SUITES = ("movingai", "paper", "fused", "companion", "scenarios", "zenoh", "soak")


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {value}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {value}")
    return value


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags of `bench`: the suite and every suite's options."""
    parser.add_argument("suite", choices=SUITES, help="which benchmark to run")
    parser.add_argument("--json", metavar="FILE", default=None,
                        help='also write {"schema": 1, "machine", "date", "rows"} to FILE')
    parser.add_argument("--runs", type=_positive_int, default=None,
                        help="repetitions per measurement (suite default when omitted)")
    parser.add_argument("--maps", metavar="DIR", default=None,
                        help="directory of MovingAI maps (movingai; default ../shared/maps)")
    parser.add_argument("--queries", type=_positive_int, default=None,
                        help="scenarios per map (movingai; longest first)")
    parser.add_argument("--minutes", type=_positive_float, default=None,
                        help="duration of the soak suite in minutes")
    parser.add_argument("--speedup", type=_positive_float, default=None,
                        help="sim speed-up of the closed-loop suites (scenarios, soak)")


def run(args: argparse.Namespace) -> int:
    """Import `rover_planner.bench_<suite>` and run it; a suite not built yet is bad input.
    SIGTERM stops it as Ctrl-C does (children stopped, exit 130)."""
    from rover_planner.cli import CliError

    module_name = f"rover_planner.bench_{args.suite}"
    try:
        module = importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name == module_name:
            raise CliError(f"suite {args.suite} is not built yet") from None
        raise

    def on_term(_sig, _frame):
        # the Ctrl-C path: every suite stops the processes it started in `finally`
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, on_term)
    try:
        return int(module.run(args) or 0)
    finally:
        signal.signal(signal.SIGTERM, old)
