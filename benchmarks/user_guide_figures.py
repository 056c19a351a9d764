"""The figures docs/user-guide.md quotes, measured the way a user gets them (issue #17: the
guide had typed figures no script produced, and they had gone stale).

Three tables, printed as Markdown:

* the demo: ``terranav demo --json`` (the packaged comma2k19 sample);
* ``terranav kitti DRIVE --mode M --time-offset 0`` for the six modes on KITTI
  2011_10_03_0042 (seed 0, no outage, forward filter), and the two filters with the default
  ``--time-offset estimate``;
* every ``examples/*.toml`` through :func:`terranav.pipeline.run_config` -- what ``terranav
  run examples/X.toml`` does (no output folder) -- except ``bench_kfgins_hour.toml``, whose
  row is ``benchmarks/accuracy.py``'s (it needs the generated bench hour).

Usage::

    python benchmarks/user_guide_figures.py            # all three (a few minutes)
    python benchmarks/user_guide_figures.py --only demo|kitti|examples
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

KITTI_0042 = ROOT.parent / "shared" / "data" / "kitti_raw_2011_10_03_drive_0042_extract"


def _cli(args: list[str]) -> dict:
    from typer.testing import CliRunner

    from terranav.cli import app

    res = CliRunner().invoke(app, args)
    if res.exit_code != 0:
        raise RuntimeError(f"terranav {' '.join(args)}: exit {res.exit_code}: {res.output.strip()[:300]}")
    return json.loads(res.stdout)


def _f(x, nd=2):
    return "–" if x is None else f"{x:.{nd}f}"


def demo_table() -> list[str]:
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        s = _cli(["demo", "--out", str(Path(d) / "demo"), "--json"])
        wall = time.perf_counter() - t
    out = ["### terranav demo", "", "| solution | horizontal RMSE [m] | max [m] | outage max (RMS) [m] |",
           "|---|---|---|---|"]
    for name, m in s["fusion"].items():
        out.append(f"| {name} | {_f(m.get('horizontal_rmse_m'))} | {_f(m.get('horizontal_max_m'))} | "
                   f"{_f(m.get('outage_horizontal_error_max_rms_m'))} |")
    io = s["ins_only"]
    out += ["", f"INS only over {io['seconds']:.0f} s: {io['final_horizontal_drift_m']:.1f} m drift "
                f"({io['drift_percent_of_distance']:.1f} % of {io['distance_m']:.0f} m); wall time {wall:.1f} s"]
    return out


def kitti_table() -> list[str]:
    from terranav._modes import MODES

    out = ["### terranav kitti, 2011_10_03_0042, seed 0, no outage, forward filter", "",
           "| mode | time offset | horizontal RMSE [m] | max [m] | yaw RMSE [deg] | GNSS input RMSE [m] |",
           "|---|---|---|---|---|---|"]
    runs = [(m, "0") for m in MODES] + [(m, "estimate") for m in ("gnss-ins", "gnss-ins-odo")]
    for mode, offset in runs:
        with tempfile.TemporaryDirectory() as d:
            m = _cli(["kitti", str(KITTI_0042), "--out", str(Path(d) / "k"), "--mode", mode, "--time-offset", offset,
                      "--no-report", "--json"])
        lag = (m.get("time_offset") or {}).get("offset_s")
        off = "none" if offset == "0" else f"estimated {1e3 * lag:+.0f} ms" if lag is not None else "estimated"
        out.append(f"| {mode} | {off} | {_f(m.get('horizontal_rmse_m'))} | {_f(m.get('horizontal_max_m'))} | "
                   f"{_f(m.get('yaw_rmse_deg'))} | {_f(m.get('gnss_horizontal_rmse_m'))} |")
    return out


def examples_table() -> list[str]:
    from terranav.config import load_config
    from terranav.pipeline import run_config

    out = ["### examples/*.toml (terranav run, forward filter)", "",
           "| example | horizontal RMSE [m] | GNSS input [m] | smoothed [m] | outages: RMS of max [m] | yaw [deg] | "
           "CEP95 [m] | plausibility warnings |", "|---|---|---|---|---|---|---|---|"]
    for p in sorted((ROOT / "examples").glob("*.toml")):
        if p.name == "bench_kfgins_hour.toml":
            continue
        try:
            s = run_config(load_config(p), None).summary
        except Exception as exc:                     # a dataset missing here: say so, keep going
            out.append(f"| `{p.name}` | not run: {str(exc).splitlines()[0][:120]} | | | | | | |")
            continue
        warn = "; ".join(s.get("warnings") or []) or "none"
        if s.get("horizontal_rmse_m") is None:
            out.append(f"| `{p.name}` | no reference (innovations only: -2 log L "
                       f"{_f(s.get('innovation_neg2ll'), 1)}) | | | | | | {warn} |")
            continue
        out.append(f"| `{p.name}` | {_f(s.get('horizontal_rmse_m'), 3)} | {_f(s.get('gnss_horizontal_rmse_m'))} | "
                   f"{_f(s.get('smoothed_horizontal_rmse_m'), 3)} | {_f(s.get('outage_horizontal_error_max_rms_m'))} | "
                   f"{_f(s.get('yaw_rmse_deg'))} | {_f(s.get('cep95_m'))} | {warn} |")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=("demo", "kitti", "examples"))
    a = ap.parse_args()
    tables = {"demo": demo_table, "kitti": kitti_table, "examples": examples_table}
    for name, fn in tables.items():
        if a.only in (None, name):
            print("\n".join(fn()) + "\n", flush=True)


if __name__ == "__main__":
    main()
