"""Where the time of ``terranav run examples/bench_kfgins_hour.toml`` goes, stage by stage
(issue #16): one in-process run of the CLI command with timers around the stages of the
chunked path (:mod:`terranav.pipeline_chunked`).

Per stage: wall seconds and CPU seconds of the calling thread (``time.thread_time``), summed
over its calls, and the number of calls. Stages: importing the CLI; reading the text
(line blocks, then parsing them, per file); the filter (``ChunkedNavigator.push``, the
compiled loop and its per-block preparation); the solution rows as a trajectory; formatting
and writing ``solution.csv``; the metrics (reference rows in, solution rows compared,
result). ``rest`` is the run's wall time not inside a timed stage; with a prefetching
reader, time spent in another thread shows up as the waits of the main thread.

Usage::

    python benchmarks/breakdown_run.py [--config examples/bench_kfgins_hour.toml] [--repeats 1]

The data are generated as :mod:`bench_end_to_end` does. Say the machine's load (printed)
when quoting the figures.
"""

from __future__ import annotations

import argparse
import functools
import os
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import bench_end_to_end as B  # noqa: E402

T = defaultdict(lambda: [0.0, 0.0, 0])     # stage -> [wall, cpu, calls]
_depth = [0]


def _add(stage, w, c):
    acc = T[stage]
    acc[0] += w
    acc[1] += c
    acc[2] += 1


def timed_call(stage_of):
    """Decorator factory: time a function under the stage name ``stage_of(*args)``."""
    def deco(fn):
        @functools.wraps(fn)
        def wrap(*a, **k):
            w0, c0 = time.perf_counter(), time.thread_time()
            try:
                return fn(*a, **k)
            finally:
                _add(stage_of(*a, **k), time.perf_counter() - w0, time.thread_time() - c0)
        return wrap
    return deco


def timed_gen(stage_of):
    """The same for a generator function: every ``next`` is timed."""
    def deco(fn):
        @functools.wraps(fn)
        def wrap(*a, **k):
            g = fn(*a, **k)
            name = stage_of(*a, **k)
            while True:
                w0, c0 = time.perf_counter(), time.thread_time()
                try:
                    item = next(g)
                except StopIteration:
                    _add(name, time.perf_counter() - w0, time.thread_time() - c0)
                    return
                _add(name, time.perf_counter() - w0, time.thread_time() - c0)
                yield item
        return wrap
    return deco


def _file(path) -> str:
    return Path(str(path)).name


def instrument() -> None:
    from terranav import pipeline_chunked as PC
    from terranav.analysis import stream_metrics as SM
    from terranav.engine import chunked as CH
    from terranav.io import blocks as BL

    def patch(obj, name, wrapper):
        setattr(obj, name, wrapper(getattr(obj, name)))

    if hasattr(BL, "iter_line_blocks"):
        patch(BL, "iter_line_blocks", timed_gen(lambda path, *a, **k: f"read: line blocks {_file(path)}"))
    if hasattr(BL, "iter_byte_blocks"):
        patch(BL, "iter_byte_blocks", timed_gen(lambda path, *a, **k: f"read: byte blocks {_file(path)}"))
    patch(BL.BlockReader, "_read", timed_call(lambda self, *a, **k: f"read: parse {_file(self.src)}"))
    if hasattr(BL.BlockReader, "_parse_bytes"):
        patch(BL.BlockReader, "_parse_bytes", timed_call(lambda self, *a, **k: f"read: parse {_file(self.src)}"))
    patch(CH.ChunkedNavigator, "push", timed_call(lambda *a, **k: "filter: ChunkedNavigator.push"))
    patch(PC, "_block_trajectory", timed_call(lambda *a, **k: "solution rows -> Trajectory"))
    patch(BL.CsvBlockWriter, "write", timed_call(lambda *a, **k: "solution.csv: format + write"))
    patch(SM.StreamingMetrics, "add_reference", timed_call(lambda *a, **k: "metrics: add_reference"))
    patch(SM.StreamingMetrics, "add_solution", timed_call(lambda *a, **k: "metrics: add_solution"))
    patch(SM.StreamingMetrics, "result", timed_call(lambda *a, **k: "metrics: result"))
    patch(PC, "run_into", timed_call(lambda *a, **k: "TOTAL pipeline_chunked.run_into"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", type=Path, default=B.CONFIG)
    a = ap.parse_args(argv)
    B.generate()
    w0, c0 = time.perf_counter(), time.process_time()
    from terranav.cli import app
    imp_w, imp_c = time.perf_counter() - w0, time.process_time() - c0
    instrument()
    with tempfile.TemporaryDirectory(prefix="terranav-breakdown-") as tmp:
        # an untimed run first: numba cache loaded, the files in the page cache
        argv_run = ["run", str(a.config), "--out", str(Path(tmp) / "warm"), "--quiet"]
        try:
            app(argv_run, standalone_mode=False)
        except SystemExit:
            pass
        T.clear()
        w0, c0 = time.perf_counter(), time.process_time()
        try:
            app(["run", str(a.config), "--out", str(Path(tmp) / "run"), "--quiet"], standalone_mode=False)
        except SystemExit:
            pass
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    total = T.pop("TOTAL pipeline_chunked.run_into", [wall, cpu, 1])
    print(f"terranav run {a.config.name}, in process (second run), {os.cpu_count()} CPUs, load average "
          f"{', '.join(f'{x:.1f}' for x in os.getloadavg())}")
    print(f"{'stage':<44} {'wall s':>8} {'cpu s':>8} {'calls':>6}")
    print(f"{'import terranav.cli (first run only)':<44} {imp_w:8.3f} {imp_c:8.3f} {1:>6}")
    inside = 0.0
    for k in sorted(T, key=lambda s: -T[s][0]):
        w, c, n = T[k]
        inside += w
        print(f"{k:<44} {w:8.3f} {c:8.3f} {n:>6}")
    print(f"{'rest of run_into (not in a stage above)':<44} {total[0] - inside:8.3f}")
    print(f"{'run_into':<44} {total[0]:8.3f} {total[1]:8.3f}")
    print(f"{'the whole command (process CPU, all threads)':<44} {wall:8.3f} {cpu:8.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
