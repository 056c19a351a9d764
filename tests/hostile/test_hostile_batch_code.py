"""Batch files must not run code (issue 13, "terranav batch runs arbitrary code"): a kind
``"os:system"`` with ``command = "touch ..."`` ran the command. Only the built-in kinds run
by default; ``"module:function"`` kinds need ``--allow-code`` (CLI) or
``allow_code=True`` (Python)."""

from __future__ import annotations

import pytest
from _harness import assert_refused, run_cli, tree_snapshot

from terranav.batch import RunSpec, execute
from terranav.batch.spec import allow_code
from terranav.batch.tasks import resolve_callable
from terranav.core.exceptions import ConfigError


def _batch_file(tmp_path, kind="os:system"):
    marker = tmp_path / "PWNED"
    bf = tmp_path / "evil.toml"
    bf.write_text(f'[batch]\nkind = "{kind}"\nname = "x"\n[batch.params]\ncommand = "touch {marker}"\n')
    return bf, marker


def test_batch_file_with_a_code_kind_is_refused_and_runs_nothing(tmp_path):
    bf, marker = _batch_file(tmp_path)
    before = tree_snapshot(tmp_path)
    o = run_cli(["batch", bf, "--out", tmp_path / "out", "--in-process", "--quiet"], tmp_path)
    line = assert_refused(o, contains="'os:system'")
    assert "--allow-code" in line
    assert not marker.exists()
    assert tree_snapshot(tmp_path) == before          # no output folder, nothing written


@pytest.mark.parametrize("command", ["montecarlo", "sweep"])
def test_montecarlo_and_sweep_refuse_code_kinds(tmp_path, command):
    from typer.testing import CliRunner

    from terranav.cli import app

    bf, marker = _batch_file(tmp_path)
    extra = ["--runs", "2"] if command == "montecarlo" else ["--metric", "m", "--grid", "x=1,2"]
    r = CliRunner().invoke(app, [command, str(bf), "--out", str(tmp_path / "o"), "--in-process", *extra])
    assert r.exit_code == 2, r.output
    assert "'os:system'" in r.output and "--allow-code" in r.output
    assert not marker.exists() and not (tmp_path / "o").exists()


def test_python_api_needs_an_explicit_allow_code(tmp_path):
    marker = tmp_path / "PWNED"
    with pytest.raises(ConfigError, match="allow_code=True"):
        RunSpec("os:system", {"command": f"touch {marker}"})
    with pytest.raises(ConfigError, match="allow-code"):
        RunSpec.from_dict({"kind": "os:system", "params": {"command": f"touch {marker}"}})
    with pytest.raises(ConfigError, match="allow-code"):
        resolve_callable("os:system")
    # a spec built inside allow_code() carries the permission (to a worker via to_dict)
    with allow_code():
        spec = RunSpec("os:getcwd", {})
    assert spec.allow_code and spec.to_dict()["allow_code"] is True
    row = execute(spec.to_dict(), "rid")
    assert row["status"] == "failed" and "dict" in row["error"]   # ran (returns a str, not metrics)
    assert RunSpec("kitti", {"drive_dir": "x"}).to_dict().get("allow_code") is None
    assert not marker.exists()
    # the permission ends with the block, and False is explicit
    with pytest.raises(ConfigError):
        RunSpec("os:getcwd", {})
    with allow_code(), pytest.raises(ConfigError):
        RunSpec("os:getcwd", {}, allow_code=False)
