"""A full-page screenshot of a terranav report taken with headless Chromium, and the checks that
it shows the map and every figure (issue #17, acceptance bullet 3).

It runs ``terranav demo --out DIR`` (or takes an existing report folder), serves that folder on
``http://127.0.0.1:<free port>/`` with a local Leaflet copy in place of the unpkg CDN (no
connection is needed; the OpenStreetMap tiles do not load offline, so the map's background
stays grey), lets Chromium run the page's scripts (``--dump-dom`` after
``--virtual-time-budget``), and checks in the DOM it dumps:

* the Leaflet map container ``#tn-map`` was initialised (class ``leaflet-container``) and
  holds the SVG paths of every layer the report's embedded map data has: reference (stroke
  ``#222``), solution (the error colours or ``#2166ac``), GNSS fixes (``#ff7f00``, one circle
  marker each) and GNSS outages (``#e7298a``); the offline note is not shown;
* every ``<img>`` of the report is decoded by the browser (``naturalWidth > 0``; the page
  records it in ``#tn-shot-check`` after the load event).

Then it takes a PNG of the whole page (window height = the page's height), shrinks it to at
most ``--max-kb`` (default 400) and saves it (default ``docs/img/report_screenshot.png``).
It prints each check and exits 1 when one fails (2 when Chromium or Leaflet is missing).

Usage::

    python benchmarks/report_screenshot.py [--report DIR] [--out PNG] [--leaflet DIST_DIR]

``--leaflet``: a folder with Leaflet's ``leaflet.js``, ``leaflet.css`` and ``images/`` (its npm
package's ``dist/``; default ``/tmp/leaf/package/dist``, e.g. from ``npm pack leaflet@1.9.4``).
"""

from __future__ import annotations

import argparse
import functools
import http.server
import io
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
from html.parser import HTMLParser
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
CHROMIUM = Path("/usr/bin/chromium")
DEFAULT_LEAFLET = Path("/tmp/leaf/package/dist")
DEFAULT_OUT = ROOT / "docs" / "img" / "report_screenshot.png"
LAYER_STROKES = {"reference": ("#222",), "GNSS fixes": ("#ff7f00",), "GNSS outages": ("#e7298a",)}

#: appended to the served copy of the report: after the load event, the decoded size of every
#: image and the page's height, as JSON in #tn-shot-check (read back from Chromium's DOM dump)
CHECK_SCRIPT = """<script>
window.addEventListener("load", function () {
  // tick the overlays the report leaves off (the GNSS fixes), as a reader would, so that
  // every layer is drawn and counted
  var ticked = [];
  document.querySelectorAll(".leaflet-control-layers-overlays label").forEach(function (lb) {
    var box = lb.querySelector("input");
    if (box && !box.checked) { box.click(); ticked.push(lb.textContent.trim()); } });
  var imgs = Array.prototype.map.call(document.querySelectorAll("img:not(.leaflet-tile)"), function (im) {
    return {alt: im.alt, complete: im.complete, w: im.naturalWidth, h: im.naturalHeight}; });
  var pre = document.createElement("pre"); pre.id = "tn-shot-check"; pre.style.display = "none";
  pre.textContent = JSON.stringify({images: imgs, ticked: ticked, height: document.documentElement.scrollHeight});
  document.body.appendChild(pre);
});
</script>"""


_VOID = {"area", "base", "br", "col", "embed", "hr", "img", "input", "link", "meta", "source", "track", "wbr"}


class _Dom(HTMLParser):
    """The parts of a dumped DOM the checks need: the map box and its SVG paths' strokes, the
    offline note's style, the images outside the map (the figures; the map's tiles are
    images too), the map data and the check script's JSON."""

    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.map_class = None
        self.offline_style = None
        self.strokes = []
        self.n_img = 0
        self._depth = 0             # open elements inside #tn-map (0: outside)
        self._text_of = None
        self.texts = {}

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if self._depth:
            if tag == "path" and a.get("stroke"):
                self.strokes.append(a["stroke"].lower())
            if tag not in _VOID:
                self._depth += 1
        elif a.get("id") == "tn-map":
            self.map_class = a.get("class") or ""
            self._depth = 1
        elif tag == "img":
            self.n_img += 1
        if a.get("id") == "tn-map-offline":
            self.offline_style = (a.get("style") or "").replace(" ", "")
        if a.get("id") in ("tn-map-data", "tn-shot-check"):
            self._text_of = a["id"]
            self.texts[a["id"]] = ""

    def handle_startendtag(self, tag, attrs):
        self.handle_starttag(tag, attrs)
        if self._depth and tag not in _VOID:
            self._depth -= 1

    def handle_endtag(self, tag):
        if self._text_of and tag in ("script", "pre"):
            self._text_of = None
        if self._depth and tag not in _VOID:
            self._depth -= 1

    def handle_data(self, data):
        if self._text_of:
            self.texts[self._text_of] += data


def check_dom(dom: str, report_html: str | None = None) -> tuple[dict, list[str]]:
    """The checks on Chromium's dumped DOM of a report.

    Parameters
    ----------
    dom : str
        The DOM after the page's scripts ran (``chromium --dump-dom``), with the
        ``#tn-shot-check`` JSON of :data:`CHECK_SCRIPT`.
    report_html : str, optional
        The report as written (its ``<img>`` tags are the figures it references); default: the
        images counted in ``dom``.

    Returns
    -------
    counts : dict
        ``map_initialised``, SVG paths per layer, figures referenced / decoded, page height.
    failures : list of str
        One line per failed check (empty: all passed).
    """
    d = _Dom()
    d.feed(dom)
    fails = []
    counts = {"map_initialised": bool(d.map_class is not None and "leaflet-container" in d.map_class)}
    if d.map_class is None:
        fails.append("no map container #tn-map in the page")
    elif not counts["map_initialised"]:
        fails.append("the map container was not initialised by Leaflet (no leaflet-container class)")
    if d.offline_style is not None and "display:none" not in d.offline_style:
        fails.append("the offline note is shown instead of the map")
    try:
        data = json.loads(d.texts.get("tn-map-data", "").replace("<\\/", "</"))
    except json.JSONDecodeError:
        data = None
        fails.append("no embedded map data (#tn-map-data)")
    sol_colors = set()
    if data is not None:
        from terranav.analysis.maps import ERROR_COLORS

        sol_colors = {c.lower() for c in ERROR_COLORS} | {"#2166ac"}
        expected = {"solution": bool(data.get("solution")), "reference": bool(data.get("reference")),
                    "GNSS fixes": bool(data.get("gnss")), "GNSS outages": bool(data.get("outages"))}
        paths = {"solution": sum(s in sol_colors for s in d.strokes)}
        for name, strokes in LAYER_STROKES.items():
            paths[name] = sum(s in strokes for s in d.strokes)
        for name, want in expected.items():
            counts[f"SVG paths: {name}"] = paths[name]
            if want and paths[name] == 0:
                fails.append(f"map layer '{name}' has data but no SVG path")
        if data.get("gnss") and 0 < paths["GNSS fixes"] != len(data["gnss"]):
            fails.append(f"GNSS fixes: {paths['GNSS fixes']} circle markers for {len(data['gnss'])} fixes")
        if data.get("outages") and 0 < paths["GNSS outages"] != len(data["outages"]):
            fails.append(f"GNSS outages: {paths['GNSS outages']} paths for {len(data['outages'])} outages")
    try:
        chk = json.loads(d.texts.get("tn-shot-check", ""))
    except json.JSONDecodeError:
        chk = None
        fails.append("the page's load-event check (#tn-shot-check) did not run")
    n_ref = d.n_img
    if report_html is not None:
        r = _Dom()
        r.feed(report_html)
        n_ref = r.n_img
    counts["figures referenced"] = n_ref
    if n_ref == 0:
        fails.append("the report references no figure")
    if chk is not None:
        imgs = chk.get("images", [])
        ok = [im for im in imgs if im.get("complete") and (im.get("w") or 0) > 0 and (im.get("h") or 0) > 0]
        counts["figures decoded"] = len(ok)
        counts["page height [px]"] = int(chk.get("height") or 0)
        counts["overlays ticked by the check"] = ", ".join(chk.get("ticked") or []) or "none"
        for im in imgs:
            if im not in ok:
                fails.append(f"figure '{im.get('alt')}' not decoded (naturalWidth {im.get('w')})")
        if len(imgs) != n_ref:
            fails.append(f"{len(imgs)} images in the page, {n_ref} in the report")
    return counts, fails


def serving_copy(report_dir: Path, leaflet_dir: Path, work: Path) -> Path:
    """A copy of ``report_dir`` whose report.html loads Leaflet from ``/_leaflet/`` (a copy of
    ``leaflet_dir``) and carries :data:`CHECK_SCRIPT`; returns the served root."""
    from terranav.analysis.maps import LEAFLET_CSS, LEAFLET_JS

    root = work / "site"
    shutil.copytree(report_dir, root)
    shutil.copytree(leaflet_dir, root / "_leaflet")
    html = (report_dir / "report.html").read_text(encoding="utf-8")
    html = html.replace(LEAFLET_JS, "/_leaflet/leaflet.js").replace(LEAFLET_CSS, "/_leaflet/leaflet.css")
    html = html.replace("</body>", CHECK_SCRIPT + "</body>", 1)
    (root / "report.html").write_text(html, encoding="utf-8")
    return root


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


def serve(root: Path):
    """An HTTP server of ``root`` on 127.0.0.1 (free port) in a daemon thread."""
    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(_Quiet, directory=str(root)))
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    return srv


def chromium(args: list[str], profile: Path, timeout: float = 180.0) -> subprocess.CompletedProcess:
    cmd = [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
           "--no-first-run", "--disable-extensions", f"--user-data-dir={profile}",
           "--virtual-time-budget=20000", *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def shrink_png(png: Path, max_kb: float) -> tuple[int, int, int]:
    """Re-encode ``png`` as a 256-colour palette PNG within ``max_kb``, scaling the width by
    3/4 until it fits (fewer colours would drop the figures' light shadings: the outages and
    the 3-sigma bands); returns width, height and bytes."""
    from PIL import Image

    im = Image.open(png).convert("RGB")
    while True:
        buf = io.BytesIO()
        im.quantize(colors=256, method=Image.Quantize.FASTOCTREE).save(buf, format="PNG", optimize=True)
        if buf.tell() <= max_kb * 1000 or im.width < 400:
            break
        im = im.resize((im.width * 3 // 4, im.height * 3 // 4), Image.LANCZOS)
    png.write_bytes(buf.getvalue())
    return im.width, im.height, buf.tell()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--report", type=Path, help="existing folder with report.html (default: run terranav demo)")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="PNG to write")
    ap.add_argument("--leaflet", type=Path, default=DEFAULT_LEAFLET, help="Leaflet dist/ folder")
    ap.add_argument("--width", type=int, default=1200, help="window width [px]")
    ap.add_argument("--max-kb", type=float, default=400.0, help="largest PNG [kB]")
    a = ap.parse_args(argv)
    if not CHROMIUM.exists():
        print(f"error: {CHROMIUM} does not exist", file=sys.stderr)
        return 2
    if not (a.leaflet / "leaflet.js").is_file():
        print(f"error: no leaflet.js in {a.leaflet} (npm pack leaflet@1.9.4; tar xzf; --leaflet package/dist)",
              file=sys.stderr)
        return 2
    work = Path(tempfile.mkdtemp(prefix="terranav_shot_"))
    srv = None
    try:
        report = a.report
        if report is None:
            report = work / "demo"
            env = dict(os.environ, PYTHONPATH=str(ROOT / "src"))
            r = subprocess.run([sys.executable, "-m", "terranav", "demo", "--out", str(report), "-q"], env=env,
                               capture_output=True, text=True)
            if r.returncode != 0:
                print(f"error: terranav demo failed: {r.stderr.strip()[-500:]}", file=sys.stderr)
                return 1
            print(f"report: terranav demo --out {report}")
        else:
            print(f"report: {report}")
        report_html = (report / "report.html").read_text(encoding="utf-8")
        root = serving_copy(report, a.leaflet, work)
        srv = serve(root)
        url = f"http://127.0.0.1:{srv.server_address[1]}/report.html"
        print(f"served: {url} (Leaflet from {a.leaflet})")
        dom = chromium([f"--window-size={a.width},1000", "--dump-dom", url], work / "profile1")
        counts, fails = check_dom(dom.stdout, report_html)
        height = min(max(counts.get("page height [px]", 0), 1000), 16000)
        a.out.parent.mkdir(parents=True, exist_ok=True)
        raw = work / "full.png"
        shot = chromium([f"--window-size={a.width},{height}", f"--screenshot={raw}", url], work / "profile2")
        if not raw.is_file():
            fails.append(f"chromium wrote no screenshot: {shot.stderr.strip()[-300:]}")
        else:
            w, h, size = shrink_png(raw, a.max_kb)
            shutil.copyfile(raw, a.out)
            counts["screenshot"] = f"{a.out} {w}x{h} px, {size / 1000:.0f} kB (taken at {a.width}x{height})"
            if size > a.max_kb * 1000:
                fails.append(f"screenshot {size / 1000:.0f} kB > {a.max_kb:.0f} kB")
        for k, v in counts.items():
            print(f"{k}: {v}")
        for f in fails:
            print(f"FAIL: {f}")
        print("all checks passed" if not fails else f"{len(fails)} check(s) failed")
        return 1 if fails else 0
    finally:
        if srv is not None:
            srv.shutdown()
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
