"""Issue #13, "Data loss": nothing terranav did not write is deleted, outputs stay inside the
chosen folder, and an output folder is always one whole output (old or new), also under
``kill -9`` at any instant and with two runs into one folder."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from _harness import REPO, _env, assert_refused, run_cli, run_python, tree_snapshot

from terranav.core.exceptions import InputError
from terranav.io import publish
from terranav.io.publish import MANIFEST, output_folder, safe_name, verify_folder

COMMA = REPO / "src" / "terranav" / "data" / "comma2k19"
CLI = "import sys; from terranav.cli import app; sys.argv[0] = 'terranav'; app()"


def _fast_config(path: Path, name: str = "dl", whole: bool = False) -> Path:
    """The packaged comma2k19 sample, 8 s of GNSS/INS/odometry, no report (about 3.5 s of CPU
    with the start-up; ``whole``: all 60 s and the smoother, about 1 s more)."""
    text = (REPO / "examples" / "comma2k19_highway.toml").read_text()
    text = text.replace("../../shared/data/comma2k19_example_segment", str(COMMA))
    text = text.replace('name = "comma2k19_highway"', f"name = {json.dumps(name)}")
    if not whole:
        text = text.replace("smoother = true", "smoother = false\nend_s = 8.0")
    text += "report = false\n"
    path.write_text(text)
    return path


def _leftovers(parent: Path) -> list[str]:
    """Staging/retired folders, lock files and temporaries anywhere under ``parent``."""
    bad = []
    for p in parent.rglob("*"):
        n = p.name
        if n.startswith(".terranav-") or n.endswith(".terranav-lock") or n.endswith(".tmp"):
            bad.append(p.relative_to(parent).as_posix())
    return sorted(bad)


# --- numba cache -------------------------------------------------------------------------
def test_numba_cache_prunes_only_its_marked_folders(tmp_path):
    """NUMBA_CACHE_DIR pointing at a working folder: users' terranav-* folders survive (before:
    all but the newest 8 terranav-* folders were deleted by `terranav version`)."""
    work = tmp_path / "work"
    users = [work / f"terranav-run{i}" for i in range(10)]
    for d in users:
        d.mkdir(parents=True)
        (d / "solution.csv").write_text("time_s\n")
    marked = []
    for i in range(10):                                   # old caches of terranav, oldest first
        d = work / f"terranav-0.0.{i}-{i:016x}"
        d.mkdir()
        (d / ".terranav-numba-cache").write_text("")
        os.utime(d, (1e9 + i, 1e9 + i))
        marked.append(d)
    os.utime(users[0], (1.0, 1.0))                        # the oldest of all
    o = run_cli(["version"], tmp_path, env={"NUMBA_CACHE_DIR": str(work)})
    assert o.returncode == 0, o.describe()
    assert all((d / "solution.csv").is_file() for d in users)
    # the cache is configured (and pruned) when numba is first imported, as any run does
    o = run_python("import terranav, numba", tmp_path, env={"NUMBA_CACHE_DIR": str(work)})
    assert o.returncode == 0, o.describe()
    assert all((d / "solution.csv").is_file() for d in users)
    kept = sorted(p.name for p in work.iterdir() if (p / ".terranav-numba-cache").is_file())
    assert len(kept) == 8                                 # keep = 8: the new one and the 7 newest old ones
    assert [d.name for d in marked[3:]] == [k for k in kept if k in {d.name for d in marked}]


# --- names and folders -------------------------------------------------------------------
def test_safe_name_is_one_harmless_component():
    for raw in ["../../../x", "..", ".", "", "a/b\\c", "x\x00y", "\n", "é" * 300, "/etc/passwd"]:
        s = safe_name(raw)
        assert s and "/" not in s and "\\" not in s and "\x00" not in s and not s.startswith(".")
        assert len(s) <= 100 and s not in (".", "..")
        assert Path(s).name == s
    assert safe_name("kitti-0042_v1.2") == "kitti-0042_v1.2"


def test_out_naming_an_existing_file_is_refused(tmp_path):
    """`--out <existing file>`: before, FileExistsError tracebacks (or, for budget, after the
    whole computation); now one line, exit 2, the file untouched."""
    f = tmp_path / "taken.txt"
    f.write_text("keep me\n")
    cfg = _fast_config(tmp_path / "c.toml")
    csv = tmp_path / "imu.csv"
    csv.write_text("time_s,ax,ay,az,gx,gy,gz\n" + "".join(f"{i / 100},0,0,9.8,0,0,0\n" for i in range(200)))
    for args in (["run", cfg, "--out", f], ["kitti", tmp_path / "nodrive", "--out", f]):
        line = assert_refused(run_cli(args, tmp_path), contains="not a folder")
        assert "taken.txt" in line, (args, line)
    assert f.read_text() == "keep me\n"
    # the same through the other commands, in-process (cheap): exit 2, no exception escapes
    from typer.testing import CliRunner

    from terranav.cli import app

    runner = CliRunner()
    for args in (["simulate", "--out", f, "--duration", "60"], ["allan", csv, "--out", f],
                 ["budget", "--out", f, "--duration", "60", "--seeds", "1"],
                 ["demo", "--out", f], ["evaluate", csv, csv, "--out", f],
                 ["calibrate", "six-position", csv, "--out", f, "--gravity", "9.8"],
                 ["tune", cfg, "-p", "imu.accel_bias_mg", "--out", f], ["batch", cfg, "--out", f, "--in-process"],
                 ["montecarlo", cfg, "--out", f, "--runs", "2", "--in-process"],
                 ["run", cfg, "--out", f / "sub"]):
        r = runner.invoke(app, [str(a) for a in args])
        assert r.exit_code == 2 and isinstance(r.exception, SystemExit), (args, r.output)
        assert ("not a folder" if f in args else "is a file") in r.output, (args, r.output)
    assert f.read_text() == "keep me\n" and sorted(p.name for p in tmp_path.iterdir()) == ["c.toml", "imu.csv",
                                                                                          "taken.txt"]


# --- the publisher in-process --------------------------------------------------------------
def _publish(target, files: dict, **kw) -> str:
    with output_folder(target, **kw) as st:
        for rel, text in files.items():
            p = st.path / rel
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text(text)
    return st.run_id


def test_publisher_replaces_its_own_output_and_never_user_files(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "out"
    rid = _publish(out, {"a.csv": "1", "figs/b.png": "2", "c.json": "3"})
    assert verify_folder(out)["run_id"] == rid
    rid2 = _publish(out, {"a.csv": "new"})                 # files of the old run are not carried over
    assert verify_folder(out)["run_id"] == rid2 and sorted(p.name for p in out.iterdir()) == ["a.csv", MANIFEST]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    # a user's file in the folder: refused, nothing changed
    (out / "notes.txt").write_text("mine")
    snap = tree_snapshot(tmp_path)
    with pytest.raises(InputError, match="notes.txt"):
        _publish(out, {"a.csv": "x"})
    assert tree_snapshot(tmp_path) == snap
    (out / "notes.txt").unlink()
    (out / "x\nrm -rf").write_text("mine")              # a hostile name stays on one line
    with pytest.raises(InputError) as ei:
        _publish(out, {"a.csv": "x"})
    assert "\n" not in str(ei.value) and "'x\\nrm -rf'" in str(ei.value)
    (out / "x\nrm -rf").rename(out / "notes.txt")
    # an output of an older terranav (no manifest) or any other folder: refused too
    legacy = tmp_path / "legacy"
    legacy.mkdir()
    (legacy / "solution.csv").write_text("old")
    with pytest.raises(InputError, match="no terranav manifest"):
        _publish(legacy, {"a.csv": "x"})
    assert (legacy / "solution.csv").read_text() == "old"
    # an empty folder and stale temporaries of the atomic writer are fine (and the latter go)
    (tmp_path / "empty").mkdir()
    _publish(tmp_path / "empty", {"a.csv": "1"})
    (tmp_path / "empty" / ".a.csv.ab12cd_9.tmp").write_bytes(b"\0" * 1000)
    _publish(tmp_path / "empty", {"a.csv": "2"})
    verify_folder(tmp_path / "empty")
    # a folder name at the file-name limit: the lock and staging names are shortened to fit
    long = tmp_path / ("n" * 255)
    _publish(long, {"a.csv": "1"})
    _publish(long, {"a.csv": "2"})
    assert (long / "a.csv").read_text() == "2"
    # inputs inside the target, the current folder and its parents
    with pytest.raises(InputError, match="holds an input"):
        _publish(out.parent / "empty", {"a": "1"}, protect=[tmp_path / "empty" / "a.csv"])
    for bad in (".", tmp_path, tmp_path.parent):
        with pytest.raises(InputError, match="current folder"):
            _publish(bad, {"a": "1"})
    assert _leftovers(tmp_path) == []


def test_failure_inside_leaves_the_old_output_and_no_staging(tmp_path):
    out = tmp_path / "out"
    rid = _publish(out, {"a.csv": "1"})
    with pytest.raises(ZeroDivisionError):
        with output_folder(out) as st:
            (st.path / "a.csv").write_text("half")
            1 / 0
    assert verify_folder(out)["run_id"] == rid and _leftovers(tmp_path) == []


def test_lock_of_a_live_holder_refuses_and_a_dead_one_is_taken_over(tmp_path):
    import fcntl

    out = tmp_path / "out"
    lock = tmp_path / ".out.terranav-lock"
    lock.write_text("999999999 deadbeef0000\n")            # a dead holder's file, no flock on it
    rid = _publish(out, {"a.csv": "1"})
    assert verify_folder(out)["run_id"] == rid and not lock.exists()
    with output_folder(out) as st:                         # a live holder: this very process
        with pytest.raises(InputError, match=f"another terranav process \\(pid {os.getpid()}\\)"):
            with output_folder(out):
                pass
        fd = os.open(lock, os.O_RDWR)
        with pytest.raises(BlockingIOError):
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        os.close(fd)
        (st.path / "a.csv").write_text("2")
    assert (out / "a.csv").read_text() == "2" and _leftovers(tmp_path) == []


def _crash_loop(tmp_path, exchange: bool):
    """Publish over an old output in forked children, each SIGKILLed just before its k-th
    file-system call (k = 0, 1, ...), until one completes; after every kill the target is
    one whole output (or, in the two-rename fallback only, absent with the retired old
    output beside it, which the next run puts back)."""
    out = tmp_path / "out"
    old = _publish(out, {"solution.csv": "old" * 1000, "metrics.json": "{}", "fig/x.png": "png"})
    calls = ["rename", "replace", "unlink", "rmdir", "mkdir", "fsync", "ftruncate"]
    seen, k = {"old": 0, "new": 0, "absent": 0}, 0
    while True:
        pid = os.fork()
        if pid == 0:                                       # child: die at call k
            try:
                n = [0]

                def killer(f):
                    def g(*a, **kw):
                        if n[0] == k:
                            os.kill(os.getpid(), signal.SIGKILL)
                        n[0] += 1
                        return f(*a, **kw)
                    return g

                for c in calls:
                    setattr(os, c, killer(getattr(os, c)))
                publish._exchange = killer(publish._exchange) if exchange else (lambda a, b: False)
                publish.shutil.rmtree = killer(publish.shutil.rmtree)
                from terranav.io._common import atomic_open

                with output_folder(out) as st:
                    with atomic_open(st.path / "solution.csv") as f:
                        f.write("new" * 1000)
                    with atomic_open(st.path / "metrics.json") as f:
                        f.write('{"new": 1}')
            except BaseException:
                os._exit(3)
            os._exit(0)
        _, status = os.waitpid(pid, 0)
        killed = os.WIFSIGNALED(status)
        assert killed or os.waitstatus_to_exitcode(status) == 0, f"the publish failed (call {k})"
        if out.exists():
            m = verify_folder(out)
            seen["old" if m["run_id"] == old else "new"] += 1
        else:
            assert not exchange, f"target missing after a kill at call {k}"
            seen["absent"] += 1
        was_absent = not out.exists()
        publish._recover_and_clean(out)                    # what the next run does first, under its lock
        m = verify_folder(out)
        assert not was_absent or m["run_id"] == old        # the fallback's gap: the old output comes back
        assert [p for p in _leftovers(tmp_path) if not p.endswith(".terranav-lock")] == []
        if not killed:
            break
        if m["run_id"] != old:                             # published: start over from an old output
            old = _publish(out, {"solution.csv": "old" * 1000, "metrics.json": "{}", "fig/x.png": "png"})
        k += 1
    assert k > 10 and seen["old"] > 0 and seen["new"] > 0
    _publish(out, {"a": "1"})                              # a normal run after the kills: nothing left over
    assert _leftovers(tmp_path) == []
    return seen


def test_kill_at_every_step_of_publishing_leaves_one_whole_output(tmp_path):
    seen = _crash_loop(tmp_path / "x", exchange=True)
    assert seen["absent"] == 0
    seen = _crash_loop(tmp_path / "f", exchange=False)     # file systems without RENAME_EXCHANGE
    assert seen["absent"] >= 1


# --- real runs, killed and concurrent -----------------------------------------------------
def _popen_run(cfg, out, cwd):
    return subprocess.Popen([sys.executable, "-c", CLI, "run", str(cfg), "--out", str(out), "-q"], cwd=cwd,
                            env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)


def test_sigkilled_runs_leave_the_old_or_the_new_output_whole(tmp_path):
    """Before (the issue's measurement): 8 of 20 timed kills left report.html/solution.csv
    of the new run beside the old metrics.json, and hidden .NAME.xxxx.tmp files survived
    later runs. Now every kill leaves one whole output and the next run cleans up."""
    cfg = _fast_config(tmp_path / "c.toml")
    out = tmp_path / "out"
    ids = set()
    lock = tmp_path / ".out.terranav-lock"

    def started(p):                                        # the run holds the folder (start-up is over)
        while not lock.exists() and p.poll() is None:
            time.sleep(0.02)
        return time.monotonic()

    rng = random.Random(1313)
    busy, hit, attempts = None, 0, 0                       # busy: seconds from taking the lock to the end
    while hit < 3 and attempts < 20:
        attempts += 1
        p = _popen_run(cfg, out, tmp_path)
        t_lock = started(p)
        if busy is None:                                   # the old output, and the time to kill within
            assert p.wait(300) == 0, p.stderr.read().decode()   # (300 s: a cold numba cache compiles)
            busy = time.monotonic() - t_lock
        else:
            time.sleep(rng.uniform(0.0, 1.0) * busy)
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                hit += 1
            else:                                          # finished already: kill earlier next time
                busy = 0.7 * min(busy, time.monotonic() - t_lock)
            p.wait(60)
        m = verify_folder(out)                             # whole: every file as its manifest says, no other
        ids.add(m["run_id"])
    print(f"{hit} kills in {attempts} runs; {busy:.1f} s from taking the folder to the end")
    assert hit >= 3, f"only {hit} of {attempts} kills hit a running process ({busy:.1f} s holding the folder)"
    # an old-style temporary of 1 MB from an earlier version, then one more run cleans up
    with open(out / ".solution.csv.k3j5l2a_.tmp", "wb") as f:
        f.truncate(1 << 20)
    p = _popen_run(cfg, out, tmp_path)
    assert p.wait(60) == 0, p.stderr.read().decode()
    m = verify_folder(out)
    assert m["run_id"] not in ids
    assert _leftovers(tmp_path) == [], _leftovers(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.toml", "out"]


def test_two_runs_at_once_without_out_one_refused_nothing_outside(tmp_path):
    """Two runs of a configuration with run.name = "../../../x" and no --out, started
    together in tmp_path/w/a/b. Before: both exited 0 (and could mix files), and
    solution.csv and metrics.json landed in tmp_path/x, outside the working folder. Now the
    output is ./terranav-<sanitised name>/, the run that comes second while the first holds
    the folder gets one line and exit 2, and nothing appears outside the working folder."""
    import threading

    cfg = _fast_config(tmp_path / "c.toml", name="../../../x", whole=True)   # holds the folder longer
    cwd = tmp_path / "w" / "a" / "b"
    cwd.mkdir(parents=True)
    before = tree_snapshot(tmp_path)
    outcomes = [None, None]

    def go(i):
        outcomes[i] = run_cli(["run", cfg, "-q"], cwd)

    th = [threading.Thread(target=go, args=(i,)) for i in range(2)]
    for t in th:
        t.start()
    for t in th:
        t.join(120)
    codes = sorted(o.returncode for o in outcomes)
    assert codes == [0, 2], [o.describe() for o in outcomes]
    line = assert_refused(next(o for o in outcomes if o.returncode == 2), contains="another terranav process")
    assert "pid" in line
    new = sorted(set(tree_snapshot(tmp_path)) - set(before))
    assert new and all(p.startswith("w/a/b/terranav-") for p in new), new
    (out,) = list(cwd.iterdir())
    assert out.name == "terranav-" + safe_name("../../../x")
    assert {"solution.csv", "metrics.json", MANIFEST} <= {p.name for p in out.iterdir()}
    verify_folder(out)
    assert _leftovers(tmp_path) == []


# --- allan / calibrate: atomic files --------------------------------------------------------
def _static_csv(path: Path, up: int, sign: float, n: int, rng) -> Path:
    acc = rng.normal(0, 0.02, (n, 3))
    acc[:, up] += sign * 9.80665
    gyr = rng.normal(0, 1e-3, (n, 3))
    t = np.arange(n) / 100.0
    rows = np.column_stack([t, acc, gyr])
    np.savetxt(path, rows, delimiter=",", header="time_s,ax,ay,az,gx,gy,gz", comments="", fmt="%.9g")
    return path


def test_allan_and_calibrate_outputs_are_never_truncated(tmp_path):
    """A write that fails half-way (here: the file-size limit, as on a full disk; before, also
    kill -9) left imu_noise.toml / calibration.toml truncated; now the previous file stays."""
    import resource

    from terranav.cli.calibrate import _run_calibration, run_allan

    rng = np.random.default_rng(13)
    csv = _static_csv(tmp_path / "static.csv", 2, 1.0, 6000, rng)
    six = [_static_csv(tmp_path / f"p{i}.csv", i // 2, (-1.0) ** i, 500, rng) for i in range(6)]
    out = tmp_path / "out"
    run_allan(csv, out, segment="whole")
    _run_calibration("six-position", six, out, dict(gravity=9.80665, lat=None, h=0.0), 1.0, 2.0)
    names = ["imu_noise.toml", "allan.png", "allan.html", "calibration.toml", "calibration.png", "calibration.html"]
    good = {n: (out / n).read_bytes() for n in names}
    assert all(len(b) > 200 for b in good.values())
    for job in ("allan", "calibrate"):
        pid = os.fork()
        if pid == 0:
            try:
                signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
                resource.setrlimit(resource.RLIMIT_FSIZE, (100, 100))
                if job == "allan":
                    run_allan(csv, out, segment="whole")
                else:
                    _run_calibration("six-position", six, out, dict(gravity=9.80665, lat=None, h=0.0), 1.0, 2.0)
            except BaseException:
                os._exit(3)
            os._exit(0)
        _, status = os.waitpid(pid, 0)
        assert os.waitstatus_to_exitcode(status) == 3      # the writes did fail
        assert {n: (out / n).read_bytes() for n in names} == good
        assert not list(out.glob("*.tmp"))
