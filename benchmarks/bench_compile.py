"""First-run (cold numba cache) compile profile of a terranav command.

Runs a CLI command (default ``terranav demo``) in this process with ``NUMBA_CACHE_DIR``
set to an empty temporary folder, listens to numba's ``numba:compile`` events and prints

* wall and CPU time of the whole command, the number of compilations and functions;
* per compiled function: how often it was compiled (one per distinct argument-type
  signature), its own compile time (nested compilations excluded) and the inclusive one;
* every function compiled more than once, with its signatures; a signature with a
  ``Literal[...]`` argument type is a specialisation on a constant value (a call with a
  literal argument from another kernel) and is flagged.

Compile times are wall-clock and grow with the machine's load (printed); the CPU time of
the process is the figure to compare between runs.

Usage: python benchmarks/bench_compile.py [--top 40] [--keep-cache DIR] [-- CLI ARGS...]
   e.g. python benchmarks/bench_compile.py -- run examples/comma2k19_highway.toml --out /tmp/x --quiet
"""

from __future__ import annotations

import argparse
import collections
import os
import shutil
import sys
import tempfile
import time


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--top", type=int, default=40, help="functions to list (by own compile time)")
    ap.add_argument("--keep-cache", default=None, help="use this (empty) folder as NUMBA_CACHE_DIR and keep it")
    ap.add_argument("cli", nargs="*", help="terranav CLI arguments (default: demo into a temporary folder)")
    a = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="terranav-bench-compile-")
    cache = a.keep_cache or os.path.join(tmp, "numba")
    os.makedirs(cache, exist_ok=True)
    if os.listdir(cache):
        print(f"{cache} is not empty: the run would not be cold", file=sys.stderr)
        return 2
    os.environ["NUMBA_CACHE_DIR"] = cache
    argv = a.cli or ["demo", "--out", os.path.join(tmp, "demo"), "--quiet"]
    load0 = os.getloadavg()
    c0, w0 = time.process_time(), time.perf_counter()

    from numba.core import event

    class Recorder(event.Listener):
        """Own and inclusive compile time per dispatcher (nested compilations are
        subtracted from the enclosing one)."""

        def __init__(self):
            self.stack = []
            self.rows = collections.defaultdict(lambda: {"n": 0, "self": 0.0, "incl": 0.0, "sigs": []})

        def on_start(self, ev):
            self.stack.append([ev.data["dispatcher"], time.perf_counter(), 0.0])

        def on_end(self, ev):
            disp, t0, nested = self.stack.pop()
            dt = time.perf_counter() - t0
            f = disp.py_func
            row = self.rows[f"{f.__module__}.{f.__qualname__}"]
            row["n"] += 1
            row["self"] += dt - nested
            row["incl"] += dt
            row["sigs"].append(ev.data.get("args"))
            if self.stack:
                self.stack[-1][2] += dt

    rec = Recorder()
    event.register("numba:compile", rec)
    from terranav.cli.main import main as cli_main

    sys.argv = ["terranav", *argv]
    try:
        cli_main()
        rc = 0
    except SystemExit as exc:
        rc = exc.code or 0
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    rows = rec.rows
    own = sum(r["self"] for r in rows.values())
    n = sum(r["n"] for r in rows.values())
    print(f"terranav {' '.join(argv)}: exit {rc}")
    print(f"cold numba cache: wall {wall:.1f} s, CPU {cpu:.1f} s; {n} compilations of {len(rows)} functions "
          f"(compile wall time {own:.1f} s)")
    print(f"load average {load0[0]:.1f} before, {os.getloadavg()[0]:.1f} after ({os.cpu_count()} cores)")
    print(f"{'own [s]':>8s} {'incl [s]':>9s} {'n':>3s}  function")
    for name, r in sorted(rows.items(), key=lambda kv: -kv[1]["self"])[:a.top]:
        print(f"{r['self']:8.2f} {r['incl']:9.2f} {r['n']:3d}  {name}")
    multi = [(name, r) for name, r in rows.items() if r["n"] > 1]
    literal = 0
    if multi:
        print("\ncompiled more than once:")
    for name, r in sorted(multi, key=lambda kv: -kv[1]["n"]):
        print(f"  {name} ({r['n']})")
        for s in r["sigs"]:
            lit = "Literal[" in str(s)
            literal += lit and name.startswith("terranav.")
            print(f"    {'LITERAL ' if lit else ''}{str(s)[:300]}")
    print(f"\nterranav signatures specialised on a literal value: {literal}")
    shutil.rmtree(tmp, ignore_errors=True)   # the demo output and (without --keep-cache) the cache
    return 0 if rc == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
