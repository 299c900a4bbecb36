"""Shared helpers of the `bench` suites: the JSON object, statistics, tables, progress."""

from __future__ import annotations

import datetime as _dt
import json
import os
import platform
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np


def cpu_model() -> str:
    """The CPU's model name (from /proc/cpuinfo on Linux, else `platform.processor()`)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_description() -> str:
    """One line naming the machine: CPU model, cores, Python and numpy versions."""
    return (f"{cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
            f"numpy {np.__version__}, {platform.system()} {platform.release()}")


def bench_object(rows: Sequence[dict]) -> dict:
    """The `bench --json` object: {"schema": 1, "machine", "date" (UTC ISO 8601), "rows"}."""
    return {
        "schema": 1,
        "machine": machine_description(),
        "date": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "rows": list(rows),
    }


def write_json(path, obj: dict) -> None:
    """Write `obj` as indented JSON to `path` (atomically: temp file, then rename)."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(obj, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def median(values: Iterable[float]) -> float:
    """Median of `values` (nan when empty)."""
    v = np.asarray(list(values), dtype=float)
    return float(np.median(v)) if v.size else float("nan")


def p95(values: Iterable[float]) -> float:
    """95th percentile of `values` (linear interpolation; nan when empty)."""
    v = np.asarray(list(values), dtype=float)
    return float(np.percentile(v, 95)) if v.size else float("nan")


def fmt_s(seconds: float) -> str:
    """A duration in seconds, written with a unit that keeps 3 significant digits."""
    if not np.isfinite(seconds):
        return "-"
    if seconds < 1e-3:
        return f"{seconds * 1e6:.1f} us"
    if seconds < 1.0:
        return f"{seconds * 1e3:.2f} ms"
    return f"{seconds:.3f} s"


def print_table(title: str, columns: Sequence[str], rows: Sequence[Sequence[object]],
                console=None) -> None:
    """Print a rich table with `columns` and already formatted `rows`."""
    from rich.console import Console
    from rich.table import Table

    table = Table(title=title)
    for c in columns:
        table.add_column(c, justify="right" if c not in (columns[0],) else "left")
    for r in rows:
        table.add_row(*(str(x) for x in r))
    (console or Console()).print(table)


def progress(console=None):
    """A rich progress bar (description, bar, done/total, elapsed) for a bench loop."""
    from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                               TimeElapsedColumn)

    return Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                    TimeElapsedColumn(), console=console, transient=True)
