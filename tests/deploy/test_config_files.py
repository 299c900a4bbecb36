"""deploy/companion.example.toml documents every setting and loads through the real loader;
bad config files fail with one line naming the file line and the key (exit 2); the systemd
unit restarts on failure as an unprivileged user with only --config."""

import configparser
import dataclasses
import re
from pathlib import Path

import pytest

from companion.config import Config
from companion.run_config import RunSettings, load_companion_file
from rover_planner.cli import main

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "deploy" / "companion.example.toml"
UNIT = ROOT / "deploy" / "rover-planner.service"
COMMENTED_KEY = re.compile(r"(?m)^# (\w+ = )")


def test_example_loads_as_shipped():
    cfg, run = load_companion_file(EXAMPLE)
    assert cfg == Config()
    assert run.mavlink == "/dev/serial0,921600"
    assert run.log_file == "/var/log/rover-planner/companion.log"


def test_example_documents_every_setting_with_its_default(tmp_path):
    text = EXAMPLE.read_text()
    full = tmp_path / "all.toml"
    full.write_text(COMMENTED_KEY.sub(r"\1", text))   # every "# key = value" line switched on
    cfg, run = load_companion_file(full)              # so every documented key is a real key
    assert dataclasses.replace(cfg, planner={}) == Config()   # ... and shows the default
    for section in ("link", "mission", "world", "loop"):
        obj = getattr(Config(), section)
        for f in dataclasses.fields(obj):
            assert re.search(rf"(?m)^# {f.name} = .*# \S", text), \
                f"{section}.{f.name} is not in deploy/companion.example.toml: add it with its default"
    for f in dataclasses.fields(RunSettings):
        assert re.search(rf"(?m)^(# )?{f.name} = .*# \S", text), f"run.{f.name} undocumented"
    from planner.fused import FusedParams

    fields = {f.name: f.default for f in dataclasses.fields(FusedParams)}
    for key, value in cfg.planner.items():
        assert fields[key] == value, f"planner.{key}"


@pytest.mark.parametrize("body, line, words", [
    ("[link]\nstream_rate_hz = 10\n\n[loop]\n# a comment\nrate_hz = 5\nbogus = 1\n", 7,
     ["unknown key loop.bogus"]),
    ("[mission]\nretries = 3\n[world]\nrover_radius_m = \"wide\"\n", 4,
     ["world.rover_radius_m", "must be a number", "'wide'"]),
    ("[loop]\nrate_hz = 500\n", 2, ["loop.rate_hz", "out of range"]),
    ("[mission]\nmax_items = 2.5\n", 2, ["mission.max_items", "integer"]),
    ("[lop]\nrate_hz = 5\n", 1, ["unknown section [lop]"]),
    ("[run]\nmavlink = \"tcp:127.0.0.1:5760\"\nzenoh_mode = \"mesh\"\n", 3,
     ["run.zenoh_mode", "peer, client", "'mesh'"]),
    ("[run]\nmavlnk = \"tcp:127.0.0.1:5760\"\n", 2, ["unknown key run.mavlnk"]),
    ("[loop]\nrate_hx = 5\n", 2, ["unknown key loop.rate_hx (did you mean loop.rate_hz?)"]),
    ("# tuned\n[planner]\nfit_degre = 3\n", 3, ["unknown key planner.fit_degre",
                                               "did you mean planner.fit_degree?"]),
    ("[planner]\nfit = true\nfit_degree = 9\n", 3, ["FusedParams.fit_degree must be 1..7"]),
    ("loop.rate_hz = 500\n", 1, ["loop.rate_hz", "out of range"]),
])
def test_bad_config_is_one_line_naming_key_and_line(tmp_path, capsys, body, line, words):
    path = tmp_path / "companion.toml"
    path.write_text(body)
    rc = main(["companion", "--mavlink", "tcp:127.0.0.1:9", "--config", str(path), "--check"])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"rover-planner companion: error: {path}:{line}: ")
    for w in words:
        assert w in err


def test_toml_syntax_error_names_the_line(tmp_path, capsys):
    path = tmp_path / "c.toml"
    path.write_text("[loop]\nrate_hz = \n")
    assert main(["companion", "--config", str(path), "--check"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "line 2" in err


def test_no_connection_anywhere_is_bad_input(tmp_path, capsys):
    path = tmp_path / "c.toml"
    path.write_text("[loop]\nrate_hz = 5\n")
    assert main(["companion", "--config", str(path), "--check"]) == 2
    assert "[run] table" in capsys.readouterr().err


def test_systemd_unit_restarts_unprivileged_with_only_config():
    unit = configparser.ConfigParser(strict=False, interpolation=None)
    unit.optionxform = str
    unit.read_string(UNIT.read_text())
    svc = unit["Service"]
    assert svc["Restart"] == "on-failure"
    assert svc["User"] not in ("", "root") and svc["Group"] not in ("", "root")
    assert "dialout" in svc["SupplementaryGroups"]
    cmd = svc["ExecStart"].split()
    assert cmd[1:] == ["companion", "--config", "/etc/rover-planner/companion.toml"]
    assert cmd[0].endswith("/rover-planner")
    assert svc["RestartPreventExitStatus"] == "2"       # a bad config does not loop
    assert unit["Install"]["WantedBy"] == "multi-user.target"
