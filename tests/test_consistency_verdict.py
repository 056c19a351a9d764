"""The consistency verdict (terranav.analysis.consistency) on known metrics and on real runs' metrics."""

from __future__ import annotations

import math

from terranav.analysis.consistency import RATIO_BAND, assess, summary_line


def _metrics(pos=3.0, vel=3.0, att=3.0, nis_pos=3.0, smoothed_pos=None):
    m = {"nees_pos_mean": pos, "nees_pos_dof": 3, "nees_vel_mean": vel, "nees_vel_dof": 3,
         "nees_att_mean": att, "nees_att_dof": 3,
         "innovations": {"by_type": {"gnss_pos": {"nis_mean": nis_pos, "dof": 3, "accepted": 100}}}}
    if smoothed_pos is not None:
        m["smoothed"] = {"nees_pos_mean": smoothed_pos, "nees_pos_dof": 3}
    return m


def test_consistent_run():
    a = assess(_metrics())
    assert a["verdict"] == "consistent" and not a["readings"]
    assert summary_line(a).startswith("consistency: consistent (4 NEES/NIS checks")


def test_overconfident_position_and_pessimistic_gnss_noise():
    a = assess(_metrics(pos=83.3, nis_pos=0.049))
    assert a["verdict"] == "inconsistent"
    by = {c["what"]: c for c in a["checks"]}
    assert by["NEES position"]["status"] == "overconfident"
    assert "5.3x the stated sigma" in by["NEES position"]["reading"]          # sqrt(83.3 / 3)
    assert by["NIS GNSS position"]["status"] == "pessimistic"
    assert f"{math.sqrt(3 / 0.049):.1f}x too large" in by["NIS GNSS position"]["reading"]
    # the most severe first: log ratio 3.3 (position NEES) vs 4.1 (GNSS NIS)
    assert a["readings"][0].startswith("NIS GNSS position")
    line = summary_line(a)
    assert line.startswith("consistency: NOT consistent -- NIS GNSS position 0.049") and "+1 more" in line


def test_attitude_overconfident_hint_and_smoothed_block():
    a = assess(_metrics(att=23.3, smoothed_pos=26.0))
    assert a["readings"][0].startswith("attitude overconfident while position is not")
    assert any(c["what"] == "NEES position (smoothed)" and c["status"] == "overconfident" for c in a["checks"])


def test_band_edges():
    lo, hi = RATIO_BAND
    assert assess(_metrics(pos=3 * hi * 0.999))["verdict"] == "consistent"
    assert assess(_metrics(pos=3 * hi * 1.001))["verdict"] == "inconsistent"
    assert assess(_metrics(pos=3 * lo * 1.001))["verdict"] == "consistent"
    assert assess(_metrics(pos=3 * lo * 0.999))["verdict"] == "inconsistent"
    assert assess({})["verdict"] == "unknown"
