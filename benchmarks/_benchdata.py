"""Shared helpers for the benchmark scripts: generate and load the synthetic KF-GINS-format
data of ../shared/bench (cached under benchmarks/.cache), read through the C++ reference
tool's text formats (:mod:`terranav.io.kfgins`). The filter settings FORMAT.md gives for
the C++ reference run live in examples/bench_kfgins_hour.toml."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from terranav.io import kfgins
from terranav.core.types import GnssData

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
BENCH = Path(os.environ.get("TERRANAV_SHARED", REPO.parent / "shared")) / "bench"


def generate(duration: float, rate: int = 200, noiseless: bool = False, outdir: Path | None = None) -> Path:
    """Run the shared generator once and cache its output."""
    tag = f"d{int(duration)}_r{rate}{'_nl' if noiseless else ''}"
    out = outdir or HERE / ".cache" / tag
    if (out / "truth.nav").exists():
        return out
    out.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, str(BENCH / "gen_kfgins_data.py"), "--duration", str(duration), "--rate", str(rate),
           "--outdir", str(out)]
    if noiseless:
        cmd.append("--noiseless")
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return out


def load_kfgins(folder: Path):
    """``(imu, gnss, truth)`` of a generated folder, read with :mod:`terranav.io.kfgins`:
    ImuData (increments), GnssData (antenna, ``simulated=True``), truth Trajectory (IMU centre)."""
    folder = Path(folder)
    imu, _ = kfgins.read_imu(folder / "imu.txt")
    gnss, _ = kfgins.read_gnss(folder / "gnss.txt")
    gnss.simulated = True
    truth, _ = kfgins.read_nav(folder / "truth.nav")
    return imu, gnss, truth


def load(folder: Path):
    """IMU increments, GNSS fixes and the truth as an 11-column array (KF-GINS units:
    degrees) of a generated folder."""
    imu, gnss, tr = load_kfgins(folder)
    truth = np.column_stack([tr.extra["week"], tr.t, np.degrees(tr.lla[:, :2]), tr.lla[:, 2], tr.v_n,
                             np.degrees(tr.rpy)])
    truth[:, 10] = np.mod(truth[:, 10], 360.0)
    return imu, gnss, truth


def add_gnss_velocity(gnss: GnssData, truth: np.ndarray, sigma: float = 0.1, seed: int = 0) -> GnssData:
    """Attach a simulated 1-sigma ``sigma`` velocity to each fix (truth at the fix epoch)."""
    rng = np.random.default_rng(seed)
    v = np.c_[[np.interp(gnss.t, truth[:, 1], truth[:, 5 + i]) for i in range(3)]].T
    v = v + rng.standard_normal(v.shape) * sigma
    return GnssData(gnss.t, gnss.lla, gnss.std_ned, v, np.full(v.shape, sigma), gnss.source, simulated=True)
