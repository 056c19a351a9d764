"""The filter's consistency verdict: is the stated sigma honest on this run?

A filter is consistent when its errors are as large as it says: the normalised estimation
error squared (NEES, against a reference) and the normalised innovation squared (NIS, no
reference needed) average to their degrees of freedom ``d`` (METRICS.md, "Consistency").
On one real run the epochs are correlated in time, so the chi-square band of a mean over N
independent samples is far too narrow to judge by; the verdict uses the band of the mean
*ratio* ``mean / d`` that the project holds its real-data runs to (issue #15): between 1/3
and 2, i.e. NEES and NIS of a 3-dof block between 1 and 6.

- ratio above the band: the filter is **overconfident** there -- its errors are about
  ``sqrt(ratio)`` times the sigma it states;
- ratio below the band: **pessimistic** -- the stated sigma is about ``sqrt(1/ratio)``
  times too large (for NIS: the measurement noise is set too large, or the measurement
  errors are correlated in time, which white-noise updates cannot represent);
- in the band: consistent.

:func:`assess` turns a run's ``metrics.json`` content into the checks, a verdict and a
one-line reading per check; :func:`summary_line` is the line the CLI prints.
"""

from __future__ import annotations

import math

#: accepted band of mean / dof (issue #15: NEES and NIS of a 3-dof block within [1, 6])
RATIO_BAND = (1.0 / 3.0, 2.0)

_BLOCK = {"pos": "position", "vel": "velocity", "att": "attitude"}
_TYPE = {"gnss_pos": "GNSS position", "gnss_vel": "GNSS velocity", "odometer": "odometer/NHC",
         "nhc": "NHC", "zupt": "ZUPT", "zaru": "ZARU"}


def _status(ratio: float) -> str:
    if not math.isfinite(ratio):
        return "undefined"
    if ratio > RATIO_BAND[1]:
        return "overconfident"
    if ratio < RATIO_BAND[0]:
        return "pessimistic"
    return "consistent"


def _nees_checks(m: dict, which: str) -> list[dict]:
    out = []
    for b, name in _BLOCK.items():
        mean = m.get(f"nees_{b}_mean")
        if mean is None:
            continue
        dof = int(m.get(f"nees_{b}_dof", 3))
        r = float(mean) / dof
        st = _status(r)
        reading = ""
        if st == "overconfident":
            reading = f"{name} errors are {math.sqrt(r):.1f}x the stated sigma"
        elif st == "pessimistic":
            reading = f"stated {name} sigma is {math.sqrt(1 / r):.1f}x larger than the errors"
        out.append({"what": f"NEES {name}" + (" (smoothed)" if which == "smoothed" else ""), "kind": "nees",
                    "block": b, "solution": which, "dof": dof, "mean": float(mean), "ratio": r,
                    "band": [RATIO_BAND[0] * dof, RATIO_BAND[1] * dof], "status": st, "reading": reading})
    return out


def _nis_checks(m: dict) -> list[dict]:
    inn = m.get("innovations") or {}
    out = []
    for typ, d in (inn.get("by_type") or {}).items():
        if not isinstance(d, dict) or d.get("nis_mean") is None or not d.get("accepted"):
            continue
        dof = int(d.get("dof", 1))
        r = float(d["nis_mean"]) / dof
        st = _status(r)
        name = _TYPE.get(typ, typ)
        reading = ""
        if st == "pessimistic":
            reading = (f"{name} noise set {math.sqrt(1 / r):.1f}x too large for its innovations, or its errors "
                       "are correlated in time")
        elif st == "overconfident":
            reading = (f"{name} innovations {math.sqrt(r):.1f}x larger than predicted: its noise is set too "
                       "small, or the state is overconfident")
        out.append({"what": f"NIS {name}", "kind": "nis", "type": typ, "solution": "forward", "dof": dof,
                    "mean": float(d["nis_mean"]), "ratio": r, "band": [RATIO_BAND[0] * dof, RATIO_BAND[1] * dof],
                    "status": st, "reading": reading})
    return out


def assess(metrics: dict) -> dict:
    """Consistency checks of one run.

    Parameters
    ----------
    metrics : dict
        A run's ``metrics.json`` content: ``nees_{pos,vel,att}_mean`` / ``_dof`` (with a
        reference), ``smoothed`` (the same for the smoothed solution) and
        ``innovations.by_type`` (NIS per measurement type, always there).

    Returns
    -------
    dict
        ``verdict`` ("consistent", "inconsistent" or "unknown"), ``checks`` (one dict per
        NEES block and NIS type: mean, dof, ratio, band, status, reading), ``readings``
        (the lines worth telling the user, most severe first) and ``band_ratio``.
    """
    checks = _nees_checks(metrics, "forward")
    if isinstance(metrics.get("smoothed"), dict):
        checks += _nees_checks(metrics["smoothed"], "smoothed")
    checks += _nis_checks(metrics)
    readings = []
    fwd = {c["block"]: c for c in checks if c["kind"] == "nees" and c["solution"] == "forward"}
    if ("att" in fwd and fwd["att"]["status"] == "overconfident"
            and fwd.get("pos", {}).get("status") != "overconfident"):
        readings.append("attitude overconfident while position is not: an unmodelled time offset or "
                        "mounting misalignment?")
    bad = sorted((c for c in checks if c["status"] in ("overconfident", "pessimistic")),
                 key=lambda c: -abs(math.log(c["ratio"])) if c["ratio"] > 0 else -1e9)
    readings += [f"{c['what']} {c['mean']:.3g} (expected {c['dof']}): {c['reading']}" for c in bad]
    if not checks:
        verdict = "unknown"
    elif any(c["status"] == "overconfident" for c in checks):
        verdict = "inconsistent"
    elif bad:
        verdict = "inconsistent"
    else:
        verdict = "consistent"
    return {"verdict": verdict, "band_ratio": list(RATIO_BAND), "checks": checks, "readings": readings}


def summary_line(assessment: dict) -> str:
    """One line for the CLI: the verdict and the most severe reading."""
    v = assessment.get("verdict", "unknown")
    n = len(assessment.get("checks", []))
    if v == "consistent":
        return f"consistency: consistent ({n} NEES/NIS checks within mean/dof {RATIO_BAND[0]:.2g}-{RATIO_BAND[1]:g})"
    if v == "unknown":
        return "consistency: not assessed (no NEES or NIS available)"
    r = assessment.get("readings") or []
    more = f" (+{len(r) - 1} more in metrics.json)" if len(r) > 1 else ""
    return f"consistency: NOT consistent -- {r[0] if r else ''}{more}"
