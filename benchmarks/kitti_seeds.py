"""KITTI 0042 defaults over GNSS seeds 0-9, seed 0 reported beside the mean (issue #15).

``terranav kitti <0042> --mode M --seed S`` simulates the GNSS fixes (and the odometer)
from the OXTS reference with seed ``S``; one seed is one draw of that noise, so a figure
of seed 0 alone may be lucky or unlucky. This script builds exactly the run configuration
the CLI builds (:func:`terranav.experiments.kitti.kitti_run_config` with the CLI's
defaults: reference init, time offset estimated, no outage), runs it through
:func:`terranav.pipeline.run_config` for every seed, and prints one markdown table:
seed 0 and the mean (and the spread) over the seeds of the forward horizontal RMSE, yaw
RMSE and the forward NEES of position, velocity and attitude (METRICS.md).

Usage::

    python benchmarks/kitti_seeds.py [--modes gnss-ins gnss-ins-odo] [--seeds 10]
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DRIVE = REPO.parent / "shared" / "data" / "kitti_raw_2011_10_03_drive_0042_extract"
FIGURES = (("horizontal_rmse_m", "fwd RMSE [m]"), ("yaw_rmse_deg", "yaw RMSE [deg]"),
           ("nees_pos_mean", "NEES pos"), ("nees_vel_mean", "NEES vel"), ("nees_att_mean", "NEES att"))


def seed_metrics(mode: str, seed: int, drive=DRIVE) -> dict:
    """The ``metrics.json`` content of ``terranav kitti DRIVE --mode MODE --seed SEED``
    (every other option at its CLI default), computed without an output folder."""
    from terranav.experiments.kitti import kitti_run_config
    from terranav.pipeline import run_config

    cfg = kitti_run_config(drive, mode=mode, seed=seed, time_offset="estimate", write_report=False)
    return run_config(cfg, None).metrics


def table(modes, seeds) -> list[str]:
    """Markdown rows: per mode, seed 0, the mean and the std over ``seeds``."""
    lines = ["| run | seeds | " + " | ".join(f"{h} seed 0 / mean (std)" for _, h in FIGURES) + " |",
             "|---|---|" + "---|" * len(FIGURES)]
    for mode in modes:
        vals = {k: [] for k, _ in FIGURES}
        for s in seeds:
            m = seed_metrics(mode, s)
            for k, _ in FIGURES:
                vals[k].append(float(m.get(k, np.nan)))
            print(f"  {mode} seed {s}: " + ", ".join(f"{k} {vals[k][-1]:.4g}" for k, _ in FIGURES), flush=True)
        cells = []
        for k, _ in FIGURES:
            v = np.asarray(vals[k])
            cells.append(f"{v[0]:.3g} / {np.nanmean(v):.3g} ({np.nanstd(v):.2g})")
        lines.append(f"| terranav kitti 0042 --mode {mode} | {seeds[0]}-{seeds[-1]} | " + " | ".join(cells) + " |")
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--modes", nargs="*", default=["gnss-ins", "gnss-ins-odo"])
    ap.add_argument("--seeds", type=int, default=10, help="seeds 0..N-1 (default 10)")
    a = ap.parse_args(argv)
    warnings.filterwarnings("ignore", category=DeprecationWarning)
    lines = table(a.modes, list(range(a.seeds)))
    print()
    print("\n".join(lines))


if __name__ == "__main__":
    main()
