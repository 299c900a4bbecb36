"""`--log-file PATH`: a rotating log with one line per companion event.

Events (connected, mission uploaded with item count and checksum, replanned and why, HOLD and
why, goal reached ...) go to the logger `companion.events` as one `key=value` line each; the
file also takes every WARNING and above from the rest of the process. Lines never span more
than one line (newlines in messages and tracebacks are folded into ` | `), times are UTC ISO
8601. Rotation is `logging.handlers.RotatingFileHandler` (size based, numbered backups), so a
rover that runs for weeks keeps at most `(backups + 1) * max_bytes` of log.
"""

from __future__ import annotations

import json
import logging
import logging.handlers
import time
from pathlib import Path

EVENTS_LOGGER = "companion.events"
DEFAULT_MAX_BYTES = 1_000_000
DEFAULT_BACKUPS = 5

events_log = logging.getLogger(EVENTS_LOGGER)


class OneLineFormatter(logging.Formatter):
    """`2026-12-14T17:40:01.123Z INFO companion.events: mission_uploaded items=12 ...`."""

    converter = time.gmtime

    def __init__(self) -> None:
        super().__init__("%(asctime)s.%(msecs)03dZ %(levelname)s %(name)s: %(message)s",
                         datefmt="%Y-%m-%dT%H:%M:%S")

    def format(self, record: logging.LogRecord) -> str:
        """The record on one line."""
        return super().format(record).replace("\r", "").replace("\n", " | ")


def _value(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (int, bool)) or v is None:
        return json.dumps(v)
    text = str(v)
    if text and all(c.isalnum() or c in "._-:/+" for c in text):
        return text
    return json.dumps(text)


def format_event(kind: str, fields: dict) -> str:
    """`kind key=value ...` with strings quoted when they hold spaces (JSON string syntax)."""
    parts = [kind] + [f"{k}={_value(v)}" for k, v in fields.items()]
    return " ".join(parts)


def log_event(kind: str, **fields) -> None:
    """Write one event line to the events logger (a no-op unless a handler is set up)."""
    events_log.info(format_event(kind, fields))


class _EventsOrWarnings(logging.Filter):
    def filter(self, record: logging.LogRecord) -> bool:
        return record.name == EVENTS_LOGGER or record.levelno >= logging.WARNING


def setup_log_file(path: str | Path, *, max_bytes: int = DEFAULT_MAX_BYTES,
                   backups: int = DEFAULT_BACKUPS) -> logging.Handler:
    """Attach a rotating file handler at `path` (events + warnings); returns it.

    The events logger is set to INFO and does not propagate (events are not repeated on
    stderr); warnings of every other logger reach the file through the root logger.
    Call `close_log_file(handler)` to detach it.
    """
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    handler = logging.handlers.RotatingFileHandler(p, maxBytes=max_bytes, backupCount=backups,
                                                   encoding="utf-8")
    handler.setFormatter(OneLineFormatter())
    handler.addFilter(_EventsOrWarnings())
    events_log.setLevel(logging.INFO)
    events_log.propagate = False
    events_log.addHandler(handler)
    logging.getLogger().addHandler(handler)
    return handler


def close_log_file(handler: logging.Handler) -> None:
    """Detach and close a handler from `setup_log_file`."""
    events_log.removeHandler(handler)
    logging.getLogger().removeHandler(handler)
    handler.close()
