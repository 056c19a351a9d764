"""Sizes of the map outputs (issue #17 point 3) on shipped run configurations, and a headless
Chromium screenshot of report.html when ``/usr/bin/chromium`` exists.

Each example runs through :func:`terranav.pipeline.run_config` -- what ``terranav run
examples/X.toml --out DIR`` does -- with ``[output] formats`` extended by ``kml`` and
``geojson``; printed per example: solution rows, the points of each map layer (thinned to
at most ``terranav.io.geo.MAX_POINTS``), and the sizes of report.html, solution.kml and
solution.geojson.

Usage::

    python benchmarks/report_map.py [EXAMPLE ...]      # default: kitti_0042_highway husky_rosbag
    python benchmarks/report_map.py --screenshot OUT.png
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
CHROMIUM = Path("/usr/bin/chromium")


def run_example(name: str, out: Path) -> dict:
    from terranav.config import load_config
    from terranav.io.geo import MAX_POINTS
    from terranav.pipeline import run_config

    cfg = load_config(ROOT / "examples" / f"{name}.toml")
    cfg.output.formats = list(dict.fromkeys([*cfg.output.formats, "kml", "geojson"]))
    res = run_config(cfg, out)
    html = (out / "report.html").read_text()
    m = re.search(r'<script type="application/json" id="tn-map-data">(.*?)</script>', html, re.S)
    d = json.loads(m.group(1)) if m else {}
    mb = lambda p: round((out / p).stat().st_size / 1e6, 2)   # noqa: E731
    return {"example": name, "solution rows": len(res.solution), "max points per layer": MAX_POINTS,
            "map: solution": len(d.get("solution") or []), "map: reference": len(d.get("reference") or []),
            "map: GNSS": len(d.get("gnss") or []), "map: outages": len(d.get("outages") or []),
            "report.html [MB]": mb("report.html"), "solution.kml [MB]": mb("solution.kml"),
            "solution.geojson [MB]": mb("solution.geojson")}


def screenshot(html: Path, png: Path) -> str:
    if not CHROMIUM.exists():
        return f"no screenshot: {CHROMIUM} does not exist (not installed by default)"
    subprocess.run([str(CHROMIUM), "--headless", "--disable-gpu", "--no-sandbox", "--window-size=1280,2400",
                    "--virtual-time-budget=15000", f"--screenshot={png}", html.as_uri()], check=True,
                   capture_output=True, timeout=120)
    return f"screenshot: {png} ({png.stat().st_size} bytes)"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("examples", nargs="*", default=["kitti_0042_highway", "husky_rosbag"])
    ap.add_argument("--screenshot", type=Path, default=Path("report_map.png"))
    a = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="terranav_map_"))
    rows = []
    try:
        for name in a.examples:
            rows.append(run_example(name, tmp / name))
        keys = list(rows[0])
        print("| " + " | ".join(keys) + " |")
        print("|" + "---|" * len(keys))
        for r in rows:
            print("| " + " | ".join(str(r[k]) for k in keys) + " |")
        print(screenshot(tmp / a.examples[0] / "report.html", a.screenshot.resolve()))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
