"""The `[run]` section of a companion config file: what the command-line flags say, for a service.

`rover-planner companion --config FILE` is everything a systemd unit needs: besides the tunables
(`[link]`, `[mission]`, `[world]`, `[loop]`, `[planner]`, read by `companion.config`), the file
may hold a `[run]` table naming the connection, the prior map, the outputs and the Zenoh bus.
A flag given on the command line wins over the file. Unknown keys and wrong types are a
`ConfigError` naming the key and the file line, like every other config error.

```toml
[run]
mavlink = "/dev/serial0,921600"       # pymavlink connection string (--mavlink)
map = "/var/lib/rover-planner/site.yaml"   # prior map (--map), any GridMap.load format
log_file = "/var/log/rover-planner/companion.log"   # --log-file
record = "/var/lib/rover-planner/flight.jsonl"      # --record
save_missions = "/var/lib/rover-planner/missions"   # --save-missions
zenoh = true                           # false = --no-zenoh
zenoh_mode = "peer"                    # --zenoh-mode peer|client
zenoh_connect = ["tcp/192.168.1.10:7447"]           # --zenoh-connect (repeatable)
zenoh_listen = ["tcp/127.0.0.1:7447"]               # --zenoh-listen (repeatable)
signing_key_file = "/etc/rover-planner/signing.key" # 64 hex digits (--signing-key), kept out of this file
auto_arm = false                       # --auto-arm
log_level = "INFO"                     # --log-level
```
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from companion.config import Config, ConfigError, _line_of, config_from_dict

_STR_KEYS = ("mavlink", "map", "log_file", "record", "save_missions", "signing_key_file",
             "zenoh_mode", "log_level")
_LIST_KEYS = ("zenoh_connect", "zenoh_listen")
_BOOL_KEYS = ("zenoh", "auto_arm")
_CHOICES = {"zenoh_mode": ("peer", "client"), "log_level": ("DEBUG", "INFO", "WARNING", "ERROR")}


@dataclass(frozen=True)
class RunSettings:
    """The `[run]` table; None (or an empty list) where the file says nothing."""

    mavlink: str | None = None
    map: str | None = None
    log_file: str | None = None
    record: str | None = None
    save_missions: str | None = None
    signing_key_file: str | None = None
    zenoh_mode: str | None = None
    log_level: str | None = None
    zenoh: bool | None = None
    auto_arm: bool | None = None
    zenoh_connect: list = field(default_factory=list)
    zenoh_listen: list = field(default_factory=list)


def run_settings(table, text: str = "", source: str = "config") -> RunSettings:
    """Validate a parsed `[run]` table; ConfigError names `source:line` and the key."""

    def where(key):
        line = _line_of(text, "run", key) if text else None
        return f"{source}:{line}" if line else source

    if not isinstance(table, dict):
        raise ConfigError(f"{where(None)}: [run] must be a table")
    out = {}
    for key, value in table.items():
        if key in _STR_KEYS:
            if not isinstance(value, str) or not value.strip():
                raise ConfigError(f"{where(key)}: run.{key} must be a non-empty string, "
                                  f"got {value!r}")
            if key in _CHOICES and value not in _CHOICES[key]:
                raise ConfigError(f"{where(key)}: run.{key} must be one of "
                                  f"{', '.join(_CHOICES[key])}, got {value!r}")
        elif key in _LIST_KEYS:
            if not (isinstance(value, list) and all(isinstance(v, str) and v for v in value)):
                raise ConfigError(f"{where(key)}: run.{key} must be a list of endpoint strings, "
                                  f"got {value!r}")
        elif key in _BOOL_KEYS:
            if not isinstance(value, bool):
                raise ConfigError(f"{where(key)}: run.{key} must be true or false, got {value!r}")
        else:
            known = ", ".join(sorted(_STR_KEYS + _LIST_KEYS + _BOOL_KEYS))
            raise ConfigError(f"{where(key)}: unknown key run.{key} (known: {known})")
        out[key] = value
    return RunSettings(**out)


def load_companion_file(path: str | Path | None) -> tuple[Config, RunSettings]:
    """(tunables, [run] settings) of a companion config file (None: defaults, no settings).

    Raises FileNotFoundError, or ConfigError naming the file, line and key.
    """
    if path is None:
        return Config(), RunSettings()
    p = Path(path)
    text = p.read_text(encoding="utf-8")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: {exc}") from None
    run = run_settings(data.pop("run", {}), text, str(p))
    return config_from_dict(data, text=text, source=str(p)), run


def read_signing_key_file(path: str) -> str:
    """The hex text of a signing-key file (whitespace stripped); OSError when unreadable."""
    return Path(path).read_text(encoding="ascii").strip()
