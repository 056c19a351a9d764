"""Run terranav as an untrusted-input user would, in a subprocess with bounded resources.

Every hostile case of ``tests/hostile/`` goes through :func:`run_cli` (the command line) or
:func:`run_python` (a library call), and is then checked by :func:`assert_refused`:

- exit status 2 (a user error), exactly one line on stderr, no traceback;
- peak resident memory of the child (``ru_maxrss`` from ``os.wait4``) at most
  ``MAX_RSS_MB``; the child also runs under an address-space limit (``RLIMIT_AS``) of
  ``AS_LIMIT_MB`` so that a runaway allocation fails fast instead of exhausting the machine
  (the limit is above the ~520 MB of virtual memory that importing numpy/numba maps);
- wall time at most ``MAX_WALL_S`` (the child is killed at ``KILL_S``).

The inputs are generated at test time in ``tmp_path`` (no large files live in the
repository); sparse files and compressed bombs keep the disk cost small.
"""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]

MAX_RSS_MB = 500.0      #: the issue's bound on peak memory for a hostile input
AS_LIMIT_MB = 2048      #: address-space cap of the child (a safety net, not the assertion)
MAX_WALL_S = 10.0       #: the issue's bound on the time to refuse
KILL_S = 60.0           #: a child still running then is killed (the test fails on time)


@dataclass
class Outcome:
    """What a child process did: exit status, output, peak RSS [MB] and wall time [s]."""

    returncode: int
    stdout: str
    stderr: str
    max_rss_mb: float
    wall_s: float
    timed_out: bool = False

    def describe(self) -> str:
        err = self.stderr if len(self.stderr) < 2000 else self.stderr[:1000] + " ... " + self.stderr[-800:]
        return (f"exit {self.returncode}, {self.max_rss_mb:.0f} MB, {self.wall_s:.1f} s"
                f"{' (killed: timeout)' if self.timed_out else ''}\nstderr: {err}")


#: A small launcher between the test process and the child. ``ru_maxrss`` of a process
#: includes the resident size of the image it was forked from, and pytest's process is
#: hundreds of MB late in a suite; so the launcher (a fresh, small interpreter) forks the real
#: child, applies the address-space limit in it, reaps it with ``wait4`` and writes the
#: child's own peak RSS [KiB] to the file named by its first argument.
_LAUNCHER = """
import os, resource, signal, sys
out, lim, argv = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
pid = os.fork()
if pid == 0:
    resource.setrlimit(resource.RLIMIT_AS, (lim, lim))
    try:
        os.execv(argv[0], argv)
    finally:
        os._exit(127)
signal.signal(signal.SIGTERM, lambda *a: os.kill(pid, signal.SIGKILL))
_, status, ru = os.wait4(pid, 0)
with open(out, "w") as f:
    f.write(str(ru.ru_maxrss))
code = os.waitstatus_to_exitcode(status)
os._exit(code if code >= 0 else 128 - code)
"""


def _env(extra=None) -> dict:
    env = dict(os.environ)
    src = str(REPO / "src")
    env["PYTHONPATH"] = src + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    env["COLUMNS"] = "200"
    if extra:
        env.update(extra)
    return env


def _wait4_run(argv, cwd, env, stdin_data=None) -> Outcome:
    """Run ``argv`` and reap it with ``os.wait4`` to get this child's own ``ru_maxrss``."""
    import threading

    import tempfile

    fd, rss_file = tempfile.mkstemp(prefix="terranav-rss-")
    os.close(fd)
    t0 = time.monotonic()
    launcher = [sys.executable, "-S", "-c", _LAUNCHER, rss_file, str(AS_LIMIT_MB * 1024 * 1024), *map(str, argv)]
    p = subprocess.Popen(launcher, cwd=cwd, env=env, stdin=subprocess.PIPE if stdin_data else subprocess.DEVNULL,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    chunks = {"out": [], "err": []}

    def pump(stream, key, cap=4 << 20):
        n = 0
        while True:
            b = stream.read(65536)
            if not b:
                break
            if n < cap:                     # keep the first 4 MiB; drain the rest
                chunks[key].append(b[: cap - n])
            n += len(b)
        chunks[key + "_bytes"] = n

    th = [threading.Thread(target=pump, args=(p.stdout, "out"), daemon=True),
          threading.Thread(target=pump, args=(p.stderr, "err"), daemon=True)]
    for t in th:
        t.start()
    if stdin_data:
        try:
            p.stdin.write(stdin_data)
        except BrokenPipeError:
            pass
    if p.stdin:
        p.stdin.close()
    timed_out = False
    status = rusage = None
    while True:
        pid, status, rusage = os.wait4(p.pid, os.WNOHANG)
        if pid:
            break
        if time.monotonic() - t0 > KILL_S:
            timed_out = True
            os.killpg(p.pid, signal.SIGKILL)
            pid, status, rusage = os.wait4(p.pid, 0)
            break
        time.sleep(0.02)
    wall = time.monotonic() - t0
    code = os.waitstatus_to_exitcode(status)
    p.returncode = 128 - code if code > 128 and not timed_out else code   # the launcher: 128 + signal
    try:
        with open(rss_file) as f:
            child_rss_kib = float(f.read() or "nan")
    except OSError:
        child_rss_kib = float("nan")
    finally:
        os.unlink(rss_file)
    for t in th:
        t.join(5)
    out = b"".join(chunks["out"]).decode("utf-8", "replace")
    err = b"".join(chunks["err"]).decode("utf-8", "replace")
    if chunks.get("err_bytes", 0) > len(err):
        err += f"\n[... {chunks['err_bytes']} bytes on stderr in all]"
    rss = child_rss_kib if child_rss_kib == child_rss_kib else rusage.ru_maxrss
    return Outcome(p.returncode, out, err, rss / 1024.0, wall, timed_out)


def run_cli(args, cwd, env=None, stdin_data: bytes | None = None) -> Outcome:
    """``terranav ARGS`` in ``cwd`` (``python -m terranav.cli``), bounded as described above."""
    argv = [sys.executable, "-c", "import sys; from terranav.cli import app; sys.argv[0] = 'terranav'; app()",
            *map(str, args)]
    return _wait4_run(argv, cwd, _env(env), stdin_data)


def run_python(code: str, cwd, env=None) -> Outcome:
    """``python -c CODE`` in ``cwd``, bounded as described above."""
    return _wait4_run([sys.executable, "-c", code], cwd, _env(env))


def assert_refused(o: Outcome, *, contains: str | None = None, max_rss_mb: float = MAX_RSS_MB,
                   max_wall_s: float = MAX_WALL_S) -> str:
    """Check the outcome of a hostile case; returns the one stderr line.

    Exit 2, one non-empty line on stderr without ``Traceback``, peak RSS and wall time
    within bounds, and (``contains``) a substring of the message.
    """
    info = o.describe()
    assert not o.timed_out, f"hung: {info}"
    assert o.returncode == 2, f"expected exit 2: {info}"
    lines = [ln for ln in o.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, f"expected one line on stderr, got {len(lines)}: {info}"
    assert "Traceback" not in o.stderr, info
    assert len(lines[0]) <= 600, f"message of {len(lines[0])} characters: {info}"
    assert o.max_rss_mb <= max_rss_mb, f"peak RSS {o.max_rss_mb:.0f} MB > {max_rss_mb:.0f} MB: {info}"
    assert o.wall_s <= max_wall_s, f"took {o.wall_s:.1f} s > {max_wall_s:.0f} s: {info}"
    if contains is not None:
        assert contains.lower() in lines[0].lower(), f"{contains!r} not in the message: {info}"
    return lines[0]


def tree_snapshot(root: Path) -> dict:
    """{relative path: (size, mtime_ns)} of every file under ``root`` (to prove nothing changed)."""
    root = Path(root)
    snap = {}
    for p in root.rglob("*"):
        if p.is_file() and not p.is_symlink():
            st = p.stat()
            snap[p.relative_to(root).as_posix()] = (st.st_size, st.st_mtime_ns)
    return snap
