"""``terranav simulate``: a land-vehicle drive with known truth, written in the KF-GINS
text formats together with a run configuration that processes it.

The drive is :func:`terranav.sim.trajectory.demo_drive` (stand-still start, accelerations,
turns, hills, stops); the IMU is the ideal IMU of that trajectory
(:func:`terranav.sim.imu.ideal_imu`, increments) corrupted with the errors of an IMU
preset (:func:`terranav.sim.imu.corrupt_imu`, seed ``seed``); GNSS fixes of the IMU point
with white noise ``gnss_sigma`` per horizontal axis and twice that vertically
(:func:`terranav.sim.gnss.simulate_gnss`, seed ``seed + 1``). Times are seconds from the
start (inside one GPS week, as the format requires).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..core.exceptions import ConfigError

__all__ = ["simulate_drive"]


def simulate_drive(out_dir, *, duration: float = 600.0, imu_grade: str = "mems", imu_rate: float = 100.0,
                   gnss_rate: float = 1.0, gnss_sigma: float = 1.0, seed: int = 0) -> dict:
    """Write ``imu.txt``, ``gnss.txt``, ``truth.nav`` and ``config.toml`` into ``out_dir``;
    returns a JSON-ready summary (files, duration, distance, settings).

    The folder is published as a whole (:func:`terranav.io.publish.output_folder`): a
    previous ``terranav simulate`` output there is replaced only once the new one is
    complete; a file, a folder holding other files, or a concurrent writer is refused
    (``InputError``).
    """
    from ..core.imu import get_preset

    if not (np.isfinite(duration) and 60.0 <= duration <= 86400.0):
        raise ConfigError(f"--duration: expected 60 .. 86400 s, got {duration!r}")
    if not (np.isfinite(imu_rate) and 10.0 <= imu_rate <= 2000.0):
        raise ConfigError(f"--imu-rate: expected 10 .. 2000 Hz, got {imu_rate!r}")
    if not (np.isfinite(gnss_rate) and 0.0 < gnss_rate <= 20.0):
        raise ConfigError(f"--gnss-rate: expected (0, 20] Hz, got {gnss_rate!r}")
    if not (np.isfinite(gnss_sigma) and gnss_sigma > 0):
        raise ConfigError(f"--gnss-sigma: expected a positive number of metres, got {gnss_sigma!r}")
    if seed < 0:
        raise ConfigError(f"--seed: expected a non-negative integer, got {seed}")
    model = get_preset(imu_grade)
    from ..io.publish import output_folder

    # written into a staging folder and published whole: the four files always belong together
    with output_folder(out_dir, command="terranav simulate") as stage:
        res = _write_drive(stage.path, model, duration, imu_rate, gnss_rate, gnss_sigma, seed)
    res["output"] = str(out_dir)
    return res


def _write_drive(out: Path, model, duration, imu_rate, gnss_rate, gnss_sigma, seed) -> dict:
    """Simulate and write the drive's files into ``out`` (the staging folder)."""
    from ..core.earth import lla_to_local_ne
    from ..io.kfgins import write_nav
    from ..io.writers import write_kfgins_gnss, write_kfgins_imu
    from .gnss import simulate_gnss
    from .imu import corrupt_imu, ideal_imu
    from .trajectory import demo_drive

    traj = demo_drive(duration)
    imu, truth = ideal_imu(traj, imu_rate, kind="increment")
    imu_c, _ = corrupt_imu(imu, model, seed=seed)
    g = simulate_gnss(traj, gnss_rate, sigma_ned=(gnss_sigma, gnss_sigma, 2.0 * gnss_sigma), seed=seed + 1).data
    write_kfgins_imu(out / "imu.txt", imu_c)
    write_kfgins_gnss(out / "gnss.txt", g)
    write_nav(out / "truth.nav", truth)
    ne = lla_to_local_ne(truth.lla, truth.lla[0])
    dist = float(np.sum(np.hypot(*np.diff(ne[:, :2], axis=0).T)))
    cfg = f'''# Simulated drive written by `terranav simulate` (truth known exactly).
# IMU preset {model.name!r} at {imu_rate:g} Hz (seed {seed}); GNSS {gnss_rate:g} Hz,
# {gnss_sigma:g} m per horizontal axis, {2 * gnss_sigma:g} m vertical (seed {seed + 1}).

[run]
name = "simulated"
title = "Simulated drive ({duration:.0f} s, {model.name} IMU): GNSS/INS against the true trajectory"
mode = "gnss-ins"
init = "reference"
smoother = true

[inputs.imu]
format = "kfgins"
path = "imu.txt"

[inputs.gnss]
format = "kfgins"
path = "gnss.txt"

[inputs.reference]
format = "kfgins"
path = "truth.nav"

[imu]
preset = "{model.name}"

[filter]
init_pos_std_m = [0.1, 0.1, 0.1]
init_vel_std_mps = [0.05, 0.05, 0.05]
init_att_std_deg = [0.5, 0.5, 1.0]
'''
    from ..io._common import atomic_open
    with atomic_open(out / "config.toml") as f:
        f.write(cfg)
    return {"output": str(out), "duration_s": float(imu.t[-1] - imu.t[0]), "distance_m": dist,
            "imu_samples": len(imu), "gnss_fixes": len(g), "imu_preset": model.name, "seed": seed,
            "files": ["imu.txt", "gnss.txt", "truth.nav", "config.toml"]}
