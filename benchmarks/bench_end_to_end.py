"""What a user gets from the command line (issue #16): one table.

* ``terranav run examples/bench_kfgins_hour.toml`` -- the shared synthetic hour
  (../shared/bench/gen_kfgins_data.py --duration 3600: 720,000 IMU increments at 200 Hz,
  3,600 GNSS fixes, KF-GINS text formats), 21 states, solution.csv, metrics against
  truth.nav, no report -- run as a subprocess, ``--repeats`` times on a warm numba cache:
  wall time, IMU samples per wall-second, peak RSS (``os.wait4`` ``ru_maxrss``) and the
  accuracy from its metrics.json (horizontal RMSE / max, yaw RMSE);
* ``terranav --help`` and ``terranav run --check`` (warm: after one untimed call);
* ``terranav demo`` cold (a fresh ``NUMBA_CACHE_DIR`` in a temporary folder: every kernel
  compiled) and warm (the same folder again).

Times are medians over the repeats. The data are generated into
``benchmarks/.cache/d3600_r200`` when missing (the folder ``_benchdata.generate(3600)``
uses, which the shipped configuration reads). ``--profile`` also runs ``terranav run``
once under cProfile and prints where its time goes (imports, reading, filter,
evaluation, writing).

Exit status 1 when a target of issue #16 is missed (throughput >= 240,000 IMU samples per
wall-second, accuracy unchanged at 0.591 m / 1.724 m / 0.185 deg, --help <= 0.5 s, cold
demo <= 25 s, warm demo <= 6 s); the table says which. Timings depend on the machine and
its load: say which when quoting them.

Usage::

    python benchmarks/bench_end_to_end.py [--repeats 3] [--profile] [--skip-demo] [--json out.json]
    python benchmarks/bench_end_to_end.py --src /path/to/other/checkout/src   # the same on another version
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
BENCH = Path(os.environ.get("TERRANAV_SHARED", REPO.parent / "shared")) / "bench"
DATA = HERE / ".cache" / "d3600_r200"
CONFIG = REPO / "examples" / "bench_kfgins_hour.toml"
CLI = "from terranav.cli import app; app()"

TARGET_RATE = 240_000             #: IMU samples per wall-second, end to end
ACCURACY = {"horizontal_rmse_m": 0.591, "horizontal_max_m": 1.724, "yaw_rmse_deg": 0.185}   # 3 decimals
TARGET_HELP_S = 0.5
TARGET_DEMO_COLD_S = 25.0
TARGET_DEMO_WARM_S = 6.0


def generate() -> Path:
    """The synthetic hour in benchmarks/.cache/d3600_r200 (generated once)."""
    if not (DATA / "truth.nav").exists():
        DATA.mkdir(parents=True, exist_ok=True)
        subprocess.run([sys.executable, str(BENCH / "gen_kfgins_data.py"), "--duration", "3600", "--rate", "200",
                        "--outdir", str(DATA)], check=True, stdout=subprocess.DEVNULL)
    return DATA


LAST_CPU = [0.0]                  #: CPU seconds (user + system, all threads) of the last :func:`timed` call


def timed(args, env, cwd=None) -> tuple[float, float, int, str]:
    """(wall s, peak RSS MB, exit status, stderr) of one subprocess (its CPU seconds in
    :data:`LAST_CPU`: on a shared machine they move far less with the load than the wall)."""
    t0 = time.perf_counter()
    p = subprocess.Popen(args, env=env, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    err = p.stderr.read().decode("utf-8", "replace")
    _, status, ru = os.wait4(p.pid, 0)
    wall = time.perf_counter() - t0
    LAST_CPU[0] = ru.ru_utime + ru.ru_stime
    p.returncode = os.waitstatus_to_exitcode(status)
    return wall, ru.ru_maxrss / 1024.0, p.returncode, err


def terranav(*args) -> list[str]:
    return [sys.executable, "-c", CLI, *args]


def check(rc, err, what):
    if rc != 0:
        sys.exit(f"{what} failed (exit {rc}): {err.strip()[-2000:]}")


def profile_run(env, out: Path) -> dict:
    """Seconds of the phases of one ``terranav run`` under cProfile (cumulative times)."""
    import pstats

    prof = out / "run.prof"
    runner = out / "runner.py"
    runner.write_text(CLI.replace("; ", "\n") + "\n")
    wall, _, rc, err = timed([sys.executable, "-m", "cProfile", "-o", str(prof), str(runner), "run", str(CONFIG),
                              "--out", str(out / "prof"), "--quiet"], env)
    check(rc, err, "terranav run under cProfile")
    st = pstats.Stats(str(prof)).stats
    phases = {"reading the inputs (pipeline.load_inputs)": ("pipeline.py", "load_inputs"),
              "filter (Navigator.run)": ("engine/navigator.py", "run"),
              "evaluation: compare": ("analysis/compare.py", "compare"),
              "evaluation: metrics": ("analysis/metrics.py", "metrics"),
              "  of which relative translation error": ("analysis/metrics.py", "relative_translation_error"),
              "writing (writers.write_solution)": ("io/writers.py", "write_solution"),
              "the whole run (pipeline._run_into)": ("pipeline.py", "_run_into"),
              "  of which prepare_run": ("pipeline.py", "prepare_run"),
              "import of terranav.cli": ("cli/__init__.py", "<module>")}
    res = {"total under cProfile": max(v[3] for v in st.values())}
    for label, (fname, func) in phases.items():
        hits = [v[3] for (f, _, fn), v in st.items() if f.endswith(os.sep + fname.replace("/", os.sep)) and fn == func]
        res[label] = max(hits) if hits else float("nan")
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3, help="timed runs of each command (median reported)")
    ap.add_argument("--profile", action="store_true", help="also one cProfile'd run: where the time goes")
    ap.add_argument("--skip-demo", action="store_true", help="no demo timings (they take a few minutes cold)")
    ap.add_argument("--src", type=Path, help="terranav source folder for the subprocesses (default: the "
                                             "environment's PYTHONPATH)")
    ap.add_argument("--json", type=Path, help="also write the figures as JSON")
    a = ap.parse_args(argv)
    generate()
    env = dict(os.environ)
    if a.src is not None:
        env["PYTHONPATH"] = str(a.src.resolve())
    rows, fails = [], []

    def row(label, value, unit, target=None, ok=None):
        rows.append((label, value, unit, target, ok))
        if ok is False:
            fails.append(label)

    with tempfile.TemporaryDirectory(prefix="terranav-bench-") as tmp:
        tmp = Path(tmp)
        # one untimed run: numba cache warm (compiled once), files in the page cache
        wall, _, rc, err = timed(terranav("run", str(CONFIG), "--out", str(tmp / "run"), "--quiet"), env)
        check(rc, err, "terranav run")
        walls, rss, cpus = [], [], []
        for _ in range(a.repeats):
            wall, peak, rc, err = timed(terranav("run", str(CONFIG), "--out", str(tmp / "run"), "--quiet"), env)
            check(rc, err, "terranav run")
            walls.append(wall)
            rss.append(peak)
            cpus.append(LAST_CPU[0])
        m = json.loads((tmp / "run" / "metrics.json").read_text())
        n = int(m["imu_samples"]) - 1               # increments propagated (the first row is the start)
        wall = statistics.median(walls)
        rate = n / wall
        row("terranav run: wall", wall, "s", None, None)
        row("terranav run: IMU samples per wall-second", rate, "1/s", f">= {TARGET_RATE:,}", rate >= TARGET_RATE)
        row("terranav run: CPU (user + system, all threads)", statistics.median(cpus), "s", None, None)
        row("  IMU samples per CPU-second", n / statistics.median(cpus), "1/s", None, None)
        row("terranav run: peak RSS", statistics.median(rss), "MB", None, None)
        for k, label in (("horizontal_rmse_m", "horizontal RMSE"), ("horizontal_max_m", "horizontal max"),
                         ("yaw_rmse_deg", "yaw RMSE")):
            v = float(m[k])
            row(f"accuracy: {label}", v, "deg" if k.endswith("deg") else "m", f"= {ACCURACY[k]:.3f}",
                round(v, 3) == ACCURACY[k])
        row("  (filter wall time inside the run)", float(m.get("filter_wall_time_s", float("nan"))), "s")

        for label, args, target in (("terranav --help", ("--help",), TARGET_HELP_S),
                                    ("terranav run --check", ("run", str(CONFIG), "--check"), None)):
            timed(terranav(*args), env)
            ts = []
            for _ in range(max(a.repeats, 5)):
                w, _, rc, err = timed(terranav(*args), env)
                check(rc, err, label)
                ts.append(w)
            w = statistics.median(ts)
            row(f"{label} (warm)", w, "s", None if target is None else f"<= {target}",
                None if target is None else w <= target)

        if not a.skip_demo:
            denv = dict(env, NUMBA_CACHE_DIR=str(tmp / "numba-cold"))
            w, _, rc, err = timed(terranav("demo", "--out", str(tmp / "demo"), "--quiet"), denv)
            check(rc, err, "terranav demo (cold)")
            row("terranav demo, cold numba cache", w, "s", f"<= {TARGET_DEMO_COLD_S:g}", w <= TARGET_DEMO_COLD_S)
            row("  CPU of the cold demo", LAST_CPU[0], "s", None, None)
            ts = []
            for _ in range(a.repeats):
                w, _, rc, err = timed(terranav("demo", "--out", str(tmp / "demo"), "--quiet"), denv)
                check(rc, err, "terranav demo (warm)")
                ts.append(w)
            w = statistics.median(ts)
            row("terranav demo, warm", w, "s", f"<= {TARGET_DEMO_WARM_S:g}", w <= TARGET_DEMO_WARM_S)
            row("  CPU of the last warm demo", LAST_CPU[0], "s", None, None)

        prof = profile_run(env, tmp) if a.profile else None

    print(f"terranav end to end (issue #16), {os.cpu_count()} CPUs, load average "
          f"{', '.join(f'{x:.1f}' for x in os.getloadavg())}; median of {a.repeats} runs")
    print(f"{'':<48} {'value':>12}  {'unit':<5} {'target':>12}  ok")
    for label, value, unit, target, ok in rows:
        v = f"{value:,.0f}" if abs(value) >= 1000 else f"{value:.3f}"
        print(f"{label:<48} {v:>12}  {unit:<5} {target or '':>12}  {'' if ok is None else ('yes' if ok else 'NO')}")
    if prof:
        print("\nterranav run under cProfile (cumulative s):")
        for k, v in prof.items():
            print(f"  {k:<46} {v:8.2f}")
    if a.json:
        a.json.write_text(json.dumps({"rows": [dict(zip(("label", "value", "unit", "target", "ok"), r))
                                               for r in rows], "profile": prof}, indent=2))
    if fails:
        print(f"\nmissed: {'; '.join(fails)}")
    return 1 if fails else 0


if __name__ == "__main__":
    sys.exit(main())
