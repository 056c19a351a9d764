"""Shared helpers for the benchmark scripts: generate and load the synthetic KF-GINS-format
data of ../shared/bench (cached under benchmarks/.cache), read through the C++ reference
tool's text formats (:mod:`terranav.io.kfgins`), and the filter configuration FORMAT.md
gives for the reference run."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from terranav import ins
from terranav.filter_config import FilterConfig, ImuNoise
from terranav.io import kfgins
from terranav.types import GnssData

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
BENCH = Path(os.environ.get("TERRANAV_SHARED", REPO.parent / "shared")) / "bench"
D2R = np.pi / 180.0
#: IMU -> GNSS antenna lever arm of the bench data, body FRD [m] (FORMAT.md)
LEVER_ARM_B = np.array([0.136, -0.301, -0.184])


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


def nav0_of(truth_traj) -> np.ndarray:
    """Initial navigation state = the truth's first row (as the reference run's yaml)."""
    return ins.nav_from(truth_traj.lla[0], truth_traj.v_n[0], truth_traj.rpy[0])


def reference_run_config(**kw) -> FilterConfig:
    """The settings FORMAT.md gives for the C++ reference run: IMU noise twice the true
    values (ARW 0.2 deg/sqrt(h), VRW 0.2 m/s/sqrt(h), gyro bias 10 deg/h, accel bias
    200 mGal, scale factors 300 ppm, correlation time 1 h), initial std 0.1 m / 0.01 m/s /
    (0.05, 0.05, 0.2) deg, the antenna lever arm, GRS80 series gravity, position-only GNSS.
    ``kw`` overrides any field (e.g. ``scale_factors=True`` for the 21-state form)."""
    noise = ImuNoise.from_datasheet(0.2, 0.2, 10.0, accel_bias_mgal=200.0, gyro_scale_ppm=300.0,
                                    accel_scale_ppm=300.0, corr_time_s=3600.0)
    base = dict(noise=noise, lever_arm_gnss_b=LEVER_ARM_B.copy(), init_pos_std=np.full(3, 0.1),
                init_vel_std=np.full(3, 0.01), init_att_std=np.array([0.05, 0.05, 0.2]) * D2R,
                ins=ins.InsOptions(gravity_model="grs80_series"), use_gnss_velocity=False)
    base.update(kw)
    return FilterConfig(**base)


def add_gnss_velocity(gnss: GnssData, truth: np.ndarray, sigma: float = 0.1, seed: int = 0) -> GnssData:
    """Attach a simulated 1-sigma ``sigma`` velocity to each fix (truth at the fix epoch)."""
    rng = np.random.default_rng(seed)
    v = np.c_[[np.interp(gnss.t, truth[:, 1], truth[:, 5 + i]) for i in range(3)]].T
    v = v + rng.standard_normal(v.shape) * sigma
    return GnssData(gnss.t, gnss.lla, gnss.std_ned, v, np.full(v.shape, sigma), gnss.source, simulated=True)
