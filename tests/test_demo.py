"""The INS-only demo on the packaged comma2k19 sample."""

from __future__ import annotations

import numpy as np
import pytest

from terranav.experiments.demo import level_from_specific_force, run_ins_demo


def test_levelling_formula():
    from terranav.core import rotation
    rpy = np.radians([3.0, -5.0, 40.0])
    f_b = rotation.euler_to_dcm(rpy).T @ np.array([0.0, 0.0, -9.8])
    r, p = level_from_specific_force(f_b)
    assert (r, p) == pytest.approx((rpy[0], rpy[1]), abs=1e-12)


def test_run_ins_demo(tmp_path):
    res = run_ins_demo(tmp_path, seconds=30)
    png = tmp_path / "ins_demo.png"
    assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "ins_demo_solution.csv").is_file()
    assert res["seconds"] == pytest.approx(30.0, abs=0.05)
    assert 500 < res["distance_m"] < 550
    # phone IMU, no aiding: metres after 10 s, tens of metres after 30 s (measured 4.4 m and 46.5 m)
    assert 0.5 < res["drift_at_10s_m"] < 15.0
    assert 10.0 < res["final_horizontal_drift_m"] < 120.0
    assert res["pitch0_deg"] == pytest.approx(-4.7, abs=1.0)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ins_demo.png", "ins_demo_solution.csv"]
