"""What an aiding sensor buys during a GNSS outage: one row per example configuration.

    python benchmarks/sensor_outage_table.py [example.toml ...]

Default: examples/comma2k19_highway.toml and every examples/comma2k19_*.toml with a
``[sensors]`` section. Each configuration runs through :func:`terranav.pipeline.run_config`
(exactly what ``terranav run`` does) into a temporary folder. Per configuration and per
outage of its ``[outages]``, on the forward solution (METRICS.md definitions):

* ``end_h``: horizontal error at the end of the outage (``horizontal_error_end_m`` of
  metrics.json: e_h at the last reference epoch <= t0 + L) [m];
* ``yaw_end``: yaw error (wrapped) at that epoch [deg];
* ``dyaw``: yaw error at the outage end minus at its start (last reference epoch <= t0),
  which cancels a constant offset between the IMU's and the reference's attitude [deg];
* ``sig_h``, ``sig_yaw``: the filter's own 1-sigma horizontal position
  (sqrt(sigma_N^2 + sigma_E^2)) and yaw (sigma of phi_D) at that epoch;
* ``rmse_h``: forward horizontal RMSE over the whole run [m];
* per configured ``[sensors.<name>]``: its updates accepted / processed and mean NIS
  (metrics.json ``innovations`` summary).

Generic over sensors: nothing here knows any particular one.

The examples name their data as ``../../shared/data/...`` (the layout of a checkout
beside ``shared/``). With ``--shared DIR`` (or ``TERRANAV_SHARED``), each configuration is
copied into a temporary ``<tmp>/repo/examples/`` beside a ``<tmp>/shared`` link to DIR
and loaded from there, so a checkout elsewhere (a git worktree) runs the same files.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import tomllib
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"


def default_configs() -> list[Path]:
    out = [EXAMPLES / "comma2k19_highway.toml"]
    for p in sorted(EXAMPLES.glob("comma2k19_*.toml")):
        if p not in out and "sensors" in tomllib.loads(p.read_text()):
            out.append(p)
    return out


def _at(t, x, tq):
    """Value of ``x`` at the last epoch of ``t`` <= ``tq`` (index too)."""
    k = int(np.searchsorted(t, tq, side="right")) - 1
    return k, x[max(k, 0)]


def _placed(path: Path, workdir: Path, shared: Path | None) -> Path:
    """``path`` itself, or (with ``shared``) its copy in ``workdir/repo/examples`` beside a
    ``workdir/shared`` link to ``shared`` (the layout the examples' relative paths assume)."""
    if shared is None:
        return path
    link = workdir / "shared"
    if not link.exists():
        link.symlink_to(Path(shared).resolve(), target_is_directory=True)
    ex = workdir / "repo" / "examples"
    ex.mkdir(parents=True, exist_ok=True)
    return Path(shutil.copy(path, ex / path.name))


def evaluate(path: Path, workdir: Path, shared: Path | None = None) -> list[dict]:
    from terranav.config import load_config
    from terranav.analysis.evaluate import compare
    from terranav.pipeline import run_config

    cfg = load_config(_placed(path, workdir, shared))
    res = run_config(cfg, workdir / path.stem)
    m = res.metrics or {}
    ref = res.inputs.reference if res.inputs is not None else None
    if ref is None:
        raise SystemExit(f"{path}: no reference, nothing to measure")
    e = compare(res.solution, ref)
    sol = res.solution
    pos_std, att_std = sol.std.get("pos_ned"), sol.std.get("att")
    sensors = {}
    by_type = (m.get("innovations") or {}).get("by_type", {})
    for name in (cfg.sensors or {}):
        s = by_type.get(name, {})
        sensors[name] = (s.get("accepted", 0), s.get("updates", 0), s.get("nis_mean", float("nan")))
    # [outages] count from the first IMU sample (the solution may start later)
    t_first = float(res.inputs.imu.t[0]) if res.inputs.imu is not None else float(sol.t[0])
    rows = []
    for o in m.get("outages", []):
        t0, t1 = o["start_s"], o["end_s"]
        k1, yaw1 = _at(e.t, e.att[:, 2], t1)
        _, yaw0 = _at(e.t, e.att[:, 2], t0)
        te = e.t[k1]
        j = min(int(np.searchsorted(sol.t, te)), len(sol.t) - 1)
        sig_h = float(np.hypot(pos_std[j, 0], pos_std[j, 1])) if pos_std is not None else float("nan")
        sig_yaw = float(np.degrees(att_std[j, 2])) if att_std is not None else float("nan")
        rows.append(dict(config=path.stem, outage=f"{t0 - t_first:.0f}+{t1 - t0:.0f}s",
                         end_h=o["horizontal_error_end_m"], yaw_end=float(np.degrees(yaw1)),
                         dyaw=float(np.degrees(np.angle(np.exp(1j * (yaw1 - yaw0))))), sig_h=sig_h,
                         sig_yaw=sig_yaw, rmse_h=m.get("horizontal_rmse_m", float("nan")), sensors=sensors))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("configs", nargs="*", type=Path, help="example TOML files (default: see module doc)")
    ap.add_argument("--shared", type=Path, default=os.environ.get("TERRANAV_SHARED"),
                    help="the shared/ folder the examples' ../../shared paths mean (default: $TERRANAV_SHARED; "
                         "unset: load the examples where they are)")
    args = ap.parse_args(argv)
    configs = args.configs or default_configs()
    rows = []
    with tempfile.TemporaryDirectory(prefix="sensor_outage_table_") as tmp:
        for p in configs:
            print(f"running {p} ...", file=sys.stderr, flush=True)
            rows += evaluate(Path(p).resolve(), Path(tmp), args.shared)
    head = (f"{'configuration':<28} {'outage':>9} {'end_h[m]':>9} {'yaw_end':>8} {'dyaw':>7} {'sig_h[m]':>9} "
            f"{'sig_yaw':>8} {'rmse_h[m]':>9}  sensors (accepted/updates, mean NIS)")
    print(head)
    print("-" * len(head))
    for r in rows:
        sens = "; ".join(f"{k} {a}/{n}, NIS {nis:.2f}" for k, (a, n, nis) in r["sensors"].items()) or "-"
        print(f"{r['config']:<28} {r['outage']:>9} {r['end_h']:>9.3f} {r['yaw_end']:>8.3f} {r['dyaw']:>7.3f} "
              f"{r['sig_h']:>9.3f} {r['sig_yaw']:>8.3f} {r['rmse_h']:>9.3f}  {sens}")
    print("\nend_h: horizontal error at the outage end (METRICS.md); yaw_end: yaw error there [deg], wrapped;\n"
          "dyaw: yaw error at the outage end minus at its start [deg]. comma2k19's reference attitude is the\n"
          "CAMERA's, not the IMU's: a constant yaw offset of a few degrees sits in yaw_end; dyaw cancels it.\n"
          "sig_h, sig_yaw: the filter's own 1-sigma at the outage end; rmse_h: forward horizontal RMSE.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
