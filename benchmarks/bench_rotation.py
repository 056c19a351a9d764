"""Speed of the numpy-side rotations (scipy's Rotation / Slerp behind terranav.core.rotation) and of
the solution-vs-reference comparison that uses them most.

Prints, per function, the milliseconds for 100,000 rotations (best of 3), and the wall time of
:func:`terranav.analysis.compare.compare` for a 1 h solution at 100 Hz (360,000 epochs) against a
10 Hz reference (36,000 epochs), the shape of the shared bench hour.

Usage::

    python benchmarks/bench_rotation.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))


def best_ms(f, *args, repeat: int = 3) -> float:
    f(*args)
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        f(*args)
        best = min(best, time.perf_counter() - t0)
    return best * 1e3


def main() -> None:
    from terranav.analysis.compare import compare
    from terranav.core import rotation as rot
    from terranav.core.types import Trajectory

    rng = np.random.default_rng(0)
    n = 100_000
    rpy = np.column_stack([rng.uniform(-3, 3, n), rng.uniform(-1.5, 1.5, n), rng.uniform(-3, 3, n)])
    C, q = rot.euler_to_dcm(rpy), rot.euler_to_quat(rpy)
    phi = rot.quat_to_rotvec(q)
    tk = np.arange(n) * 0.01
    t = np.sort(rng.uniform(0, tk[-1], n))
    print(f"| function (100,000 rotations) | ms |\n|---|---|")
    for name, args in (("euler_to_dcm", (rpy,)), ("dcm_to_euler", (C,)), ("euler_to_quat", (rpy,)),
                       ("quat_to_euler", (q,)), ("quat_to_dcm", (q,)), ("dcm_to_quat", (C,)),
                       ("quat_mult", (q, q)), ("quat_to_rotvec", (q,)), ("rotvec_to_quat", (phi,)),
                       ("slerp", (t, tk, q))):
        print(f"| {name} | {best_ms(getattr(rot, name), *args):.1f} |")
    m = 360_000
    ts = np.arange(m) * 0.01
    lla = np.column_stack([0.8 + ts * 1e-8, 0.14 + ts * 1e-8, 100 + 0 * ts])
    att = np.column_stack([0.01 * np.sin(ts), 0.02 * np.cos(ts), rot.wrap_angle(0.001 * ts)])
    sol = Trajectory(ts, lla + rng.normal(0, 1e-7, (m, 3)), np.ones((m, 3)), att + rng.normal(0, 1e-3, (m, 3)),
                     source="solution")
    ref = Trajectory(ts[::10] + 0.005, lla[::10], np.ones((m // 10, 3)), att[::10], source="reference")
    print(f"\ncompare(): 360,000 solution epochs against 36,000 reference epochs: "
          f"{best_ms(compare, sol, ref) / 1e3:.3f} s (best of 3)")


if __name__ == "__main__":
    main()
