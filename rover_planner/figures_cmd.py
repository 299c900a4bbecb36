"""`rover-planner figures --out DIR [--only NAME ...]`: the paper's figures as PNG files.

`--record FILE` draws a companion flight record (`companion --record FILE`) instead, as
`DIR/<record stem>.png` (see `rover_planner.recorddraw`).
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `figures`."""
    from rover_planner.figures import FIGURES

    parser.add_argument("--out", type=Path, default=Path("figures"),
                        help="directory for the PNG files (created; default ./figures)")
    parser.add_argument("--only", nargs="+", choices=list(FIGURES), metavar="NAME",
                        help=f"only these figures (of: {', '.join(FIGURES)})")
    parser.add_argument("--record", type=Path, default=None, metavar="FILE",
                        help="draw this flight record (companion --record) instead of the paper's")


def run(args: argparse.Namespace) -> int:
    """Write the figures; print one line per file written. Returns 0."""
    from rich.console import Console

    from rover_planner.cli import CliError
    from rover_planner.figures import render_all

    console = Console(stderr=True)
    out: Path = args.out
    if out.exists() and not out.is_dir():
        raise CliError(f"--out {out} exists and is not a directory")
    if args.record is not None:
        from rover_planner.recorddraw import draw_record

        if not args.record.is_file():
            raise CliError(f"--record {args.record}: no such file")
        try:
            print(draw_record(args.record, out / f"{args.record.stem}.png"))
        except (ValueError, UnicodeDecodeError) as exc:
            raise CliError(str(exc)) from None
        return 0
    with console.status("drawing figures") as status:
        paths = render_all(out, args.only, progress=lambda n: status.update(f"drawing {n}"))
    for p in paths:
        print(p)
    return 0
