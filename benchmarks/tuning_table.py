"""Every measured figure of docs/tuning.md's "Tuning without ground truth" section.

    python benchmarks/tuning_table.py [--jobs 2] [--work DIR] [--shared DIR] [--sim] [example.toml ...]

Default examples: examples/comma2k19_highway.toml and examples/kitti_0042_highway.toml,
tuned on the five keys of the docs (``KEYS``). Everything goes through the command line, as
a user would run it (``terranav`` = ``python -c "from terranav.cli import app; app()"``,
with this checkout's ``src`` first on PYTHONPATH):

    terranav run CONFIG --out base                                        example as written
    terranav tune CONFIG -p KEY ... --out tune_gnss                       default: GNSS score, unidentified keys kept
    terranav tune CONFIG -p KEY ... --keep-unidentified --out tune_keep   the single joint fit
    terranav tune CONFIG -p KEY ... --score all --out tune_all            every innovation scored
    terranav run tune_*/tuned_config.toml --out run_*

The reference is used only by ``terranav run``'s metrics, never by ``tune``. Per run, from
its metrics.json (METRICS.md definitions; forward solution unless marked): -2 log L of the
GNSS innovations (``innovations.neg2ll_gnss``), horizontal RMSE, worst outage error
(``outage_horizontal_error_max_rms_m``: the RMS over the outages of each outage's maximum
horizontal error; with one outage its maximum), yaw RMSE, smoothed horizontal RMSE, mean
position / attitude NEES. Per tuned key: the factor of each fit, its spread exp(1 sigma of
ln factor) from the Hessian, identified or not, and the value written to tuned_config.toml.

``--sim`` adds the simulated-drive recovery of docs/tuning.md (the fixture and the first
fit of tests/test_tuning.py, which asserts it only within 35 %): eight 3-minute drives
whose IMU errors follow the filter's model, the fit started 3x / 0.4x / 4x off; then ARW and
VRW on four of them (the test's second fit, which asserts that at least one is flagged).

Tuning runs the filter a few hundred times per fit: on a 2-core machine expect several
minutes per fit. ``--work DIR`` keeps every output folder (default: a temporary folder).
With ``--shared DIR`` (or ``TERRANAV_SHARED``), each example is copied beside a link to
DIR, so a checkout that is not beside ``shared/`` (a git worktree) runs the same files.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
DEFAULT = [EXAMPLES / "comma2k19_highway.toml", EXAMPLES / "kitti_0042_highway.toml"]
KEYS = ["imu.gyro_bias_dph", "imu.accel_bias_mg", "imu.corr_time_s", "odometer.nhc_sigma_lateral_mps",
        "odometer.sigma_mps"]
#: variant -> (row label, extra `terranav tune` options); None: the example as written
VARIANTS = {
    "base": ("example as written", None),
    "gnss": ("`tune` (GNSS score; unidentified keys kept)", []),
    "keep": ("`tune --keep-unidentified` (one joint fit)", ["--keep-unidentified"]),
    "all": ("`tune --score all` (all innovations; unidentified keys kept)", ["--score", "all"]),
}
CLI = "import sys; from terranav.cli import app; sys.argv[0] = 'terranav'; app()"


def terranav(args: list, log: Path) -> str:
    """Run the command line with ``args``; its stdout (stderr into ``log``)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src")] + [p for p in [env.get("PYTHONPATH")] if p])
    with open(log, "w") as err:
        r = subprocess.run([sys.executable, "-c", CLI, *map(str, args)], stdout=subprocess.PIPE, stderr=err,
                           text=True, env=env)
    if r.returncode != 0:
        raise SystemExit(f"terranav {' '.join(map(str, args))} failed ({r.returncode}); see {log}\n{r.stdout}")
    return r.stdout


def _placed(path: Path, workdir: Path, shared: Path | None) -> Path:
    from sensor_outage_table import _placed as placed     # the one copy of the worktree layout

    return placed(path, workdir, shared)


def variant(config: Path, work: Path, name: str) -> dict:
    """One row: (tune, then) run; the run's metrics.json and the fit's tuning.json."""
    _, opts = VARIANTS[name]
    t0 = time.time()
    fit, tuned = None, config
    if opts is not None:
        out = work / f"tune_{name}"
        fit = json.loads(terranav(["tune", config, *[a for k in KEYS for a in ("-p", k)], *opts, "--out", out,
                                   "--json"], work / f"tune_{name}.log"))
        tuned = out / "tuned_config.toml"
    run = work / f"run_{name}"
    terranav(["run", tuned, "--out", run, "--json", "-q"], work / f"run_{name}.log")
    metrics = json.loads((run / "metrics.json").read_text())
    print(f"  {config.stem} {name}: {time.time() - t0:.0f} s", file=sys.stderr, flush=True)
    return {"metrics": metrics, "fit": fit, "config": tuned}


def _value(config: Path, key: str):
    """``key``'s value (its unit) in the configuration file ``config``, defaults included."""
    from terranav.config import load_config

    return load_config(config).value_of(key)


def _g(x, fmt="{:.3f}"):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    if isinstance(x, list):
        return "[" + ", ".join(_g(v, fmt) for v in x) + "]"
    return fmt.format(x)


def _spread(sd):
    return "flat" if sd is None or not math.isfinite(sd) or sd >= math.log(100.0) else f"{math.exp(sd):.2f}"


def run_table(rows: dict) -> str:
    out = ["| configuration | -2 log L (GNSS) | forward RMSE [m] | worst outage error [m] | yaw RMSE [deg] | "
           "smoothed RMSE [m] | NEES pos / att |",
           "|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        m = r["metrics"]
        out.append(f"| {VARIANTS[name][0]} | {m['innovations']['neg2ll_gnss']:.1f} | {m['horizontal_rmse_m']:.3f} | "
                   f"{m['outage_horizontal_error_max_rms_m']:.3f} | {m['yaw_rmse_deg']:.2f} | "
                   f"{m['smoothed']['horizontal_rmse_m']:.3f} | {m['nees_pos_mean']:.1f} / "
                   f"{m['nees_att_mean']:.1f} |")
    return "\n".join(out)


def factor_table(rows: dict) -> str:
    """Per key: each fit's factor (spread), identified or not, and the value it wrote."""
    fits = [n for n in rows if rows[n]["fit"] is not None]
    head = "| key | as written | " + " | ".join(f"{VARIANTS[n][0].split(' (')[0]}: factor (×/ spread) → value"
                                               for n in fits) + " |"
    out = [head, "|---|---|" + "---|" * len(fits)]
    base = rows["base"]["config"]
    for k in KEYS:
        cells = []
        for n in fits:
            f = rows[n]["fit"]
            kept = k in f.get("kept_at_start", [])
            sd = f["factor_std"].get(k)
            if kept:
                cell = f"kept (×/ {_spread(sd)} when dropped; not identified)"
            elif k in f.get("not_significant", []):
                cell = f"kept (×/ {_spread(sd)}; identified, but the fit's gain is not significant)"
            else:
                cell = (f"{f['factor'][k]:.3g} (×/ {_spread(sd)})"
                        + ("" if f["identified"][k] else " NOT identified"
                           + (" (at bound)" if f["at_bound"][k] else "")))
                cell += f" → {_g(_value(rows[n]['config'], k), '{:.4g}')}"
            cells.append(cell)
        out.append(f"| `{k}` | {_g(_value(base, k), '{:.4g}')} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def fit_lines(rows: dict) -> str:
    out = []
    for n, r in rows.items():
        f = r["fit"]
        if f is None:
            continue
        # the run of the written file should give the fit's own -2 log L (same score); with
        # run.time_offset = "estimate" it re-estimates the offset with the tuned noise (the fit
        # keeps the starting configuration's), which moves it by a few tenths at most
        inn = r["metrics"]["innovations"]
        got = inn["neg2ll_gnss"] if f["score"] == "gnss" else inn["neg2ll"]
        same = abs(got - f["neg2ll"]) <= 0.5
        out.append(f"- {VARIANTS[n][0]}: -2 log L ({f['score']}) {f['neg2ll_start']:.1f} -> {f['neg2ll']:.1f} over "
                   f"{f['updates']} innovations, {f['evaluations']} filter runs; kept: "
                   f"{', '.join(f.get('kept_at_start', [])) or 'none'}"
                   + (f"; not significant (gain {f['significance']['gain']:.2f} < {f['significance']['threshold']:.2f}"
                      f", chi-square {100 * f['significance']['level']:.0f} % for {f['significance']['dof']} values):"
                      f" {', '.join(f['not_significant'])} kept" if f.get("not_significant") else "")
                   + f"; the run of tuned_config.toml: {got:.1f}"
                   + ("" if same else " -- NOT the fitted filter"))
    return "\n".join(out)


def simulated_recovery() -> str:
    """docs/tuning.md's simulated-drive table: the fixture and the first fit of
    tests/test_tuning.py (same drives, seeds, start and call), with the errors printed."""
    from dataclasses import replace

    sys.path.insert(0, str(ROOT / "tests"))
    from _sim_drives import tuning_drives

    from terranav.estimation import tuning

    data, true = tuning_drives()
    start = replace(true, noise=replace(true.noise, accel_bias_sigma=3.0 * true.noise.accel_bias_sigma,
                                        gyro_bias_sigma=0.4 * true.noise.gyro_bias_sigma,
                                        accel_bias_tau=4.0 * true.noise.accel_bias_tau))
    params = {"noise.accel_bias_sigma": "accelerometer bias sigma", "noise.gyro_bias_sigma": "gyro bias sigma",
              "noise.accel_bias_tau": "accelerometer correlation time"}
    res = tuning.fit_noise(data, start, list(params), score="all")
    out = [f"-2 log L (all) {res.neg2ll_start:.1f} -> {res.neg2ll:.1f}; the truth's own settings "
           f"{tuning.neg2ll(true, data, 'all')[0]:.1f}", "",
           "| parameter | error | error / marginal σ of ln(factor) | identified |", "|---|---|---|---|"]
    for p, label in params.items():
        want = float(getattr(true.noise, p[6:]))
        err = math.log(res.value[p] / want)
        out.append(f"| {label} | {100.0 * (res.value[p] / want - 1.0):+.0f} % | {err / res.factor_std[p]:+.1f} | "
                   f"{'yes' if res.identified[p] else 'no'} |")
    # the white noise densities, on the first four drives (the second fit of tests/test_tuning.py)
    white = tuning.fit_noise(data[:4], true, ["noise.gyro_arw", "noise.accel_vrw"], max_evaluations=60,
                             score="all")
    for p, label in (("noise.gyro_arw", "ARW"), ("noise.accel_vrw", "VRW")):
        kept = p in white.info.get("kept_at_start", [])
        err = "kept at the start" if kept else f"{100.0 * (white.factor[p] - 1.0):+.0f} %"
        out.append(f"| {label} (4 drives, started at the true value) | {err} (×/ {_spread(white.factor_std[p])}) | "
                   f"– | {'yes' if white.identified[p] else 'no'} |")
    out += ["", f"ARW/VRW fit (4 drives): -2 log L (all) {tuning.neg2ll(true, data[:4], 'all')[0]:.1f} at the true "
                f"values, {white.neg2ll:.1f} at the fit"]
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("configs", nargs="*", type=Path, help="example TOML files (default: comma2k19 and KITTI 0042)")
    ap.add_argument("--jobs", type=int, default=2, help="command lines run at once (default 2)")
    ap.add_argument("--work", type=Path, help="keep every output folder here (default: a temporary folder)")
    ap.add_argument("--shared", type=Path, default=os.environ.get("TERRANAV_SHARED"),
                    help="the shared/ folder the examples' ../../shared paths mean (default: $TERRANAV_SHARED; "
                         "unset: load the examples where they are)")
    ap.add_argument("--sim", action="store_true", help="also the simulated-drive recovery (tests/test_tuning.py)")
    args = ap.parse_args(argv)
    configs = [Path(p).resolve() for p in (args.configs or DEFAULT)]
    sys.path[:0] = [str(ROOT / "src"), str(Path(__file__).resolve().parent)]   # this checkout's terranav
    with tempfile.TemporaryDirectory(prefix="tuning_table_") as tmp:
        work = Path(args.work or tmp).resolve()
        jobs = {}
        with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
            for c in configs:
                w = work / c.stem
                w.mkdir(parents=True, exist_ok=True)
                placed = _placed(c, w, args.shared)
                for name in VARIANTS:
                    jobs[c.stem, name] = pool.submit(variant, placed, w, name)
        for c in configs:
            rows = {name: jobs[c.stem, name].result() for name in VARIANTS}
            print(f"## {c.relative_to(ROOT) if c.is_relative_to(ROOT) else c}: keys {', '.join(KEYS)}\n")
            print(run_table(rows) + "\n")
            print(factor_table(rows) + "\n")
            print(fit_lines(rows) + "\n")
    if args.sim:
        print("## simulated drives (tests/test_tuning.py fixture): recovery from 3x / 0.4x / 4x off\n")
        print(simulated_recovery() + "\n")
    print("regenerate with python benchmarks/tuning_table.py" + (" --sim" if args.sim else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
