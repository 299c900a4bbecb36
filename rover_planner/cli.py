"""`rover-planner` console script: one parser, one module per subcommand.

Each subcommand module exposes `add_arguments(parser)` and `run(args) -> int`. Bad input is
reported as one line on stderr with exit code 2 (`CliError`, or argparse's own errors),
never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys

#: subcommand -> (module, one-line help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "plan": ("rover_planner.plan_cmd", "plan a path on a map file and print or draw it"),
    "bench": ("rover_planner.bench_cmd", "benchmarks measured side by side with their peers"),
    "figures": ("rover_planner.figures_cmd", "regenerate the paper's figures as PNG"),
    "sim": ("sitl_mock.cli", "run the bundled mock rover autopilot (MAVLink)"),
    "companion": ("companion.cli", "run the companion planner beside an autopilot"),
    "watch": ("companion.watch", "watch rovers live over Zenoh"),
    "router": ("companion.router", "run a Zenoh router for a fleet"),
    "demo": ("rover_planner.demo", "one-command demo: mock + companion + live view"),
}


class CliError(Exception):
    """Bad input on the command line or in a file it names; printed as one line, exit 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse prints usage too otherwise)
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)


def _chosen_command(argv: list[str]) -> str | None:
    """The subcommand named on the command line (first word that is not a top-level option),
    or None when there is none or it is not a known subcommand."""
    skip = False
    for word in argv:
        if skip:
            skip = False
        elif word == "--log-level":
            skip = True
        elif word == "--":
            continue
        elif not word.startswith("-"):
            return word if word in SUBCOMMANDS else None
    return None


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The full argument parser with every available subcommand.

    `only`: import just that subcommand's module; the others are listed by name and help
    (enough for `--help` and for argparse's choice check) without importing them, so a
    `rover-planner companion` process does not hold the mock, the bench or the zenoh viewer.
    """
    parser = _Parser(prog="rover-planner",
                     description="Companion-computer path planner for MAVLink ground rovers.")
    parser.add_argument("--log-level", default="WARNING",
                        choices=["DEBUG", "INFO", "WARNING", "ERROR"],
                        help="logging level (default WARNING)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        if only is not None and name != only:
            sub.add_parser(name, help=help_text, description=help_text)
            continue
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            if exc.name and module_name.startswith(exc.name):
                continue  # subcommand not built yet
            raise
        p = sub.add_parser(name, help=help_text, description=help_text)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code."""
    words = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(only=_chosen_command(words))
    args = parser.parse_args(words)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 2
    level = getattr(args, "log_level_sub", None) or args.log_level
    logging.basicConfig(level=level, format="%(asctime)s %(levelname)s %(name)s: %(message)s",
                        stream=sys.stderr)
    try:
        return int(args._run(args) or 0)
    except CliError as exc:
        sys.stderr.write(f"rover-planner {args.command}: error: {exc}\n")
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
