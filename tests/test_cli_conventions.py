"""One CLI convention for every subcommand (issue #17 point 8), checked by walking the typer
app: -q/--quiet and --json everywhere, click-style metavars (no ``<str>``), enumerations
as choices, click's usage errors and bad choices as one line ``terranav: error:`` with
exit 2; and event times a person can read."""

from __future__ import annotations

import datetime as dt
import json
import re

import pytest
import typer
from typer.testing import CliRunner

from terranav.cli import app

runner = CliRunner()


def _leaves(cmd, path=()):
    sub = getattr(cmd, "commands", None)
    if sub:
        for name, c in sub.items():
            yield from _leaves(c, path + (name,))
    else:
        yield path, cmd


ROOT = typer.main.get_command(app)
COMMANDS = list(_leaves(ROOT))
IDS = [" ".join(p) for p, _ in COMMANDS]


def test_the_walk_finds_every_command():
    names = set(IDS)
    for expected in ("run", "kitti", "demo", "evaluate", "convert", "simulate", "config", "version", "allan",
                     "calibrate six-position", "calibrate multi-position", "tune", "budget", "batch",
                     "montecarlo", "sweep"):
        assert expected in names
    assert len(COMMANDS) >= 16


@pytest.mark.parametrize("path, cmd", COMMANDS, ids=IDS)
def test_quiet_and_json_everywhere(path, cmd):
    opts = {o for p in cmd.params for o in getattr(p, "opts", [])}
    assert {"-q", "--quiet", "--json"} <= opts, f"terranav {' '.join(path)}: {sorted(opts)}"


@pytest.mark.parametrize("path, cmd", COMMANDS, ids=IDS)
def test_help_has_click_metavars_and_choices(path, cmd):
    res = runner.invoke(app, list(path) + ["--help"])
    assert res.exit_code == 0, res.output
    assert not re.search(r"<(str|bool|float|int|path|list\[[^\]]*\])>", res.output), res.output
    for p in cmd.params:
        help_text = getattr(p, "help", "") or ""
        # an enumeration spelled in the help ("a|b|c") must be a choice of the option
        if re.search(r"\b[a-z][\w-]*\|[a-z][\w-]*\b", help_text):
            assert (p.metavar or "").startswith("["), f"{p.name}: {help_text}"


def _dummy_args(cmd, skip):
    """A value ("1") for every required parameter except ``skip``."""
    args = []
    for p in cmd.params:
        if p.name == skip or not p.required:
            continue
        if isinstance(p, typer.core.TyperArgument):
            args.append("1")
        else:
            args += [p.opts[0], "1"]
    return args


CHOICES = [(path, cmd, p) for path, cmd in COMMANDS for p in cmd.params if (p.metavar or "").startswith("[")]


def test_every_enumeration_found():
    names = {(" ".join(path), p.opts[0] if p.opts[0].startswith("-") else p.name) for path, _, p in CHOICES}
    for expected in (("kitti", "--mode"), ("kitti", "--init"), ("convert", "--format"),
                     ("evaluate", "--solution-format"), ("simulate", "--imu"), ("budget", "--imu"),
                     ("allan", "--segment"), ("tune", "--score")):
        assert expected in names


@pytest.mark.parametrize("path, cmd, param", CHOICES,
                         ids=[f"{' '.join(p)} {par.opts[0]}" for p, _, par in CHOICES])
def test_a_bad_choice_is_one_line_exit_2(path, cmd, param):
    res = runner.invoke(app, list(path) + _dummy_args(cmd, param.name) + [param.opts[0], "no-such-choice"])
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("terranav: error:"), res.output
    assert "no-such-choice" in lines[0] and param.opts[0] in lines[0]


@pytest.mark.parametrize("path, cmd", COMMANDS, ids=IDS)
def test_usage_errors_are_one_line_exit_2(path, cmd):
    res = runner.invoke(app, list(path) + ["--no-such-option"])
    assert res.exit_code == 2, res.output
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"terranav: error: terranav {' '.join(path)}:"), res.output


def test_quiet_silences_and_json_is_json(tmp_path):
    res = runner.invoke(app, ["version", "-q"])
    assert res.exit_code == 0 and res.output == ""
    assert json.loads(runner.invoke(app, ["version", "--json"]).output)["version"]
    example = runner.invoke(app, ["config", "--example"]).output
    (tmp_path / "run.toml").write_text(example)
    res = runner.invoke(app, ["config", "--check", str(tmp_path / "run.toml"), "-q"])
    assert res.exit_code == 0 and res.output == ""
    assert json.loads(runner.invoke(app, ["config", "--check", str(tmp_path / "run.toml"), "--json"]).output)["valid"]
    res = runner.invoke(app, ["config"])
    assert res.exit_code == 2 and res.output.startswith("terranav: error:")


def test_the_preset_choices_are_the_presets():
    from terranav._modes import IMU_PRESET_NAMES
    from terranav.core.imu import IMU_PRESETS

    assert IMU_PRESET_NAMES == tuple(IMU_PRESETS)


def test_event_times_read_as_seconds_since_start_and_utc():
    from terranav.core.timebase import event_time_text

    t0 = 1317652458.1544                       # KITTI 0042's first stamp, UNIX seconds
    utc = dt.datetime.fromtimestamp(t0 + 12.5, dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3]
    assert event_time_text(t0 + 12.5, t0, "UNIX seconds (UTC)") == f"t = +12.500 s ({utc}Z)"
    # a boot clock has no date: seconds since the start only
    assert event_time_text(105.25, 100.0, "seconds since boot") == "t = +5.250 s"
    assert "e+09" not in event_time_text(t0, t0, "UNIX seconds (UTC)")


def _complete(env_extra):
    """The installed ``terranav`` entry point with a completion environment (a subprocess:
    completion exits from inside click's main)."""
    import os
    import subprocess
    import sys

    env = dict(os.environ, **env_extra)
    code = "import sys; from terranav.cli import app; sys.argv = ['terranav']; app()"
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("shell", ["bash", "zsh", "fish"])
def test_shell_completion_script_is_printed(shell):
    r = _complete({"_TERRANAV_COMPLETE": f"source_{shell}"})
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    assert "_TERRANAV_COMPLETE" in r.stdout and "terranav" in r.stdout


def test_shell_completion_offers_commands_and_choices():
    r = _complete({"_TERRANAV_COMPLETE": "complete_bash", "COMP_WORDS": "terranav kitti --mode ", "COMP_CWORD": "3"})
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["ins", "odo", "gnss", "ins-odo", "gnss-ins", "gnss-ins-odo"]
    r = _complete({"_TERRANAV_COMPLETE": "complete_bash", "COMP_WORDS": "terranav ev", "COMP_CWORD": "1"})
    assert r.stdout.split() == ["evaluate"]
