"""Command-line tools for IMU calibration and Allan-variance characterisation.

``calibrate_app`` is a typer sub-application (commands ``six-position`` and
``multi-position``); ``allan_command`` is a command function. The main CLI mounts them::

    app.add_typer(calibrate_app, name="calibrate")
    app.command("allan")(allan_command)

Every command reads CSV files with the columns ``time_s, ax, ay, az`` (m/s^2) and
``gx, gy, gz`` (rad/s) -- any order, extra columns ignored, lines starting with ``#`` skipped --
and writes into ``--out``: the parameter file (TOML), a PNG figure and a self-contained HTML
report with the figure embedded.
"""

from __future__ import annotations

import base64
import csv
import html
import math
import sys
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, List, Literal, Optional

import typer

from ._common import JSON, QUIET, fail
from ..core.exceptions import InputError, TerranavError

if TYPE_CHECKING:   # numpy, terranav.estimation.allan (allantools, scipy) and terranav.estimation.calibration are
    # imported by the functions that use them: ``terranav --help`` does not pay for them
    from ..estimation import allan as _allan
    from ..estimation import calibration as _cal
    from ..core.types import ImuData

REQUIRED_COLUMNS = ("time_s", "ax", "ay", "az", "gx", "gy", "gz")

calibrate_app = typer.Typer(add_completion=False, no_args_is_help=True,
                            help="IMU calibration: six-position and multi-position methods.")


# ----------------------------------------------------------------------------------------
# CSV input
# ----------------------------------------------------------------------------------------
def read_imu_csv(path) -> ImuData:
    """Read an IMU CSV (``time_s, ax, ay, az, gx, gy, gz``; SI units) into :class:`ImuData`.

    Raises
    ------
    InputError
        Naming the file, the 1-based line and the column: missing file or columns, a field that
        is not a finite number, a short row, time not increasing, or units that are not SI.
    """
    import numpy as np

    from ..core.types import ImuData

    path = Path(path)
    src = str(path)
    if not path.is_file():
        raise InputError("file not found", src)
    rows, lines = [], []
    with open(path, newline="", encoding="utf-8") as f:
        rdr = csv.reader(f)
        header = None
        for row in rdr:
            if row and not row[0].lstrip().startswith("#") and any(c.strip() for c in row):
                header = [h.strip() for h in row]
                break
        if header is None:
            raise InputError("empty file: no header line", src)
        hline = rdr.line_num
        missing = [c for c in REQUIRED_COLUMNS if c not in header]
        if missing:
            raise InputError(f"missing column(s) {', '.join(missing)}; the header has {', '.join(header)} "
                             f"(expected {', '.join(REQUIRED_COLUMNS)})", src, line=hline, field=missing[0])
        idx = [header.index(c) for c in REQUIRED_COLUMNS]
        need = max(idx) + 1
        for row in rdr:
            if not row or row[0].lstrip().startswith("#") or not any(c.strip() for c in row):
                continue
            ln = rdr.line_num
            if len(row) < need:
                raise InputError(f"{len(row)} fields, expected {len(header)}", src, line=ln,
                                 field=header[len(row)] if len(row) < len(header) else None)
            vals = []
            for c, i in zip(REQUIRED_COLUMNS, idx):
                s = row[i].strip()
                try:
                    v = float(s)
                except ValueError:
                    raise InputError(f"not a number: {s!r}", src, line=ln, field=c) from None
                if not math.isfinite(v):
                    raise InputError(f"non-finite value {s!r}", src, line=ln, field=c)
                vals.append(v)
            rows.append(vals)
            lines.append(ln)
    if len(rows) < 2:
        raise InputError(f"only {len(rows)} data line(s)", src)
    a = np.array(rows)
    d = np.diff(a[:, 0])
    if np.any(d <= 0):
        i = int(np.argmax(d <= 0)) + 1
        raise InputError(f"time not increasing: {a[i - 1, 0]!r} then {a[i, 0]!r}", src, line=lines[i], field="time_s")
    return ImuData(a[:, 0], a[:, 4:7], a[:, 1:4], "rate", src)


# ----------------------------------------------------------------------------------------
# reports
# ----------------------------------------------------------------------------------------
def _html_report(path: Path, title: str, png: Path, sections: list[tuple[str, str]], notes: list[str]):
    img = base64.b64encode(png.read_bytes()).decode("ascii")
    parts = ["<!DOCTYPE html><html><head><meta charset='utf-8'>", f"<title>{html.escape(title)}</title>",
             "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto}table{border-collapse:collapse}"
             "td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}th{background:#eee}"
             ".warn{color:#a40}</style></head><body>", f"<h1>{html.escape(title)}</h1>"]
    for h, body in sections:
        parts.append(f"<h2>{html.escape(h)}</h2>{body}")
    if notes:
        parts.append("<h2>Notes and warnings</h2><ul>" +
                     "".join(f"<li class='warn'>{html.escape(n)}</li>" for n in notes) + "</ul>")
    parts.append(f"<h2>Figure</h2><img alt='{html.escape(title)}' style='max-width:100%' "
                 f"src='data:image/png;base64,{img}'/>")
    parts.append("</body></html>")
    from ..io._common import atomic_open

    with atomic_open(path) as f:
        f.write("\n".join(parts))


def _table(header, rows) -> str:
    out = ["<table><tr>" + "".join(f"<th>{html.escape(str(h))}</th>" for h in header) + "</tr>"]
    for r in rows:
        out.append("<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in r) + "</tr>")
    return "".join(out) + "</table>"


def _fmt(x, p=4):
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{p}g}"


def _cal_sections(cal: _cal.Calibration) -> list[tuple[str, str]]:
    import numpy as np

    from ..estimation import calibration as _cal

    s = cal.accel_scale
    ang = np.rad2deg(cal.accel_misalignment)
    rows = []
    for i, c in enumerate("xyz"):
        bs = cal.accel_bias_std[i] if cal.accel_bias_std is not None else None
        ss = cal.accel_scale_std[i] if cal.accel_scale_std is not None else None
        rows.append([c, _fmt(cal.accel_bias[i] / _cal.MG), _fmt(None if bs is None else bs / _cal.MG),
                     _fmt((s[i] - 1) * 1e6), _fmt(None if ss is None else ss * 1e6),
                     ", ".join(f"{ang[i, j]:.4f}" for j in range(3) if j != i)])
    acc = _table(["axis", "bias [mg]", "1σ [mg]", "scale error [ppm]", "1σ [ppm]", "misalignment to other axes [deg]"],
                 rows)
    gs = cal.gyro_scale
    grows = [[c, _fmt(cal.gyro_bias[i] / _cal.DPH), _fmt(None if cal.gyro_bias_std is None else cal.gyro_bias_std[i] / _cal.DPH),
              _fmt((gs[i] - 1) * 1e6)] for i, c in enumerate("xyz")]
    gyr = _table(["axis", "bias [deg/h]", "1σ [deg/h]", "scale error [ppm]"], grows)
    info = _table(["quantity", "value"], [[k, v if not isinstance(v, float) else _fmt(v, 6)]
                                           for k, v in cal.info.items() if not isinstance(v, (list, dict))]
                  + [["gravity [m/s^2]", _fmt(cal.gravity, 8)]])
    return [("Accelerometer", acc), ("Gyro", gyr), ("Fit", info)]


def _cal_plot(path: Path, imu_list: list[ImuData], cal: _cal.Calibration, intervals_s, title: str):
    import matplotlib
    import numpy as np

    from ..estimation import calibration as _cal

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 2, figsize=(12, 4.5))
    ax = axs[0]
    t_off = 0.0
    for imu in imu_list:
        ax.plot(imu.t - imu.t[0] + t_off, np.linalg.norm(imu.accel, axis=1), lw=0.6)
        t_off += imu.t[-1] - imu.t[0]
    if intervals_s and len(imu_list) == 1:
        t0 = imu_list[0].t[0]
        for a, b in intervals_s:
            ax.axvspan(a - t0, b - t0, color="g", alpha=0.2)
    ax.set_xlabel("time [s] (green: static intervals used)")
    ax.set_ylabel("|raw accel| [m/s^2]")
    ax.grid(alpha=0.3)
    ax = axs[1]
    if cal.residuals is not None and len(cal.residuals):
        ax.bar(np.arange(len(cal.residuals)), np.asarray(cal.residuals) / _cal.MG)
        ax.set_xlabel("static position")
        ax.set_ylabel("residual |A| - g [mg]")
    ax.grid(alpha=0.3)
    fig.suptitle(title)
    fig.tight_layout()
    from ..io._common import atomic_path

    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110, format="png")
    finally:
        plt.close(fig)


_fail = fail    # the shared one-line error exit (terranav.cli._common)


def _gravity(lat_deg, height_m, gravity):
    if gravity is None and lat_deg is None:
        raise InputError("give --lat-deg (and --height-m) of the calibration site, or --gravity: local gravity "
                         "is needed for the scale factors")
    return dict(gravity=gravity, lat=None if lat_deg is None else math.radians(lat_deg), h=height_m)


def read_imu_of_config(path) -> ImuData:
    """The IMU as ``terranav run`` reads it with the run configuration ``path`` -- any input
    format, a table's column mapping, units and axes -- as rates, in the reader's axes:
    neither ``rotation_deg`` nor ``[imu] calibration_file`` is applied (a calibration is
    applied to exactly these samples in a run)."""
    from ..config import load_config
    from ..core.exceptions import ConfigError
    from ..core.types import ImuData
    from ..pipeline import load_inputs

    cfg = load_config(path)
    if cfg.inputs.imu is None:
        raise ConfigError(f"{path}: no [inputs.imu] to read the IMU from")
    only = cfg.inputs.model_copy(update={"imu": cfg.inputs.imu.model_copy(update={"rotation_deg": None}),
                                         "gnss": None, "odometer": None, "reference": None})
    imu_sec = cfg.imu.model_copy(update={"calibration_file": None}) if cfg.imu is not None else None
    imu = load_inputs(cfg.model_copy(update={"inputs": only, "imu": imu_sec, "sensors": {}})).imu
    if imu.kind == "increment":
        from ..analysis.plausibility import imu_rates

        t, g, a = imu_rates(imu)
        imu = ImuData(t, g, a, kind="rate", source=imu.source, time_base=imu.time_base)
    return imu


def _read_imus(csv_files, config) -> list:
    if config is not None and csv_files:
        raise InputError("give CSV files or --config, not both")
    if config is not None:
        return [read_imu_of_config(config)]
    if not csv_files:
        raise InputError("give one or more IMU CSV files, or --config RUN.toml")
    return [read_imu_csv(p) for p in csv_files]


def _run_calibration(method: str, csv_files: List[Path], out: Path, grav: dict, window_s: float,
                     min_static_s: float, config=None) -> _cal.Calibration:
    from ..estimation import calibration as _cal
    from ..io.publish import check_out_folder, make_out_folder

    check_out_folder(out)
    imus = _read_imus(csv_files, config)
    make_out_folder(out)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", _cal.CalibrationWarning)
        if method == "six-position":
            if len(imus) == 1:
                cal = _cal.six_position_from_recording(imus[0], window_s=window_s, min_duration_s=min_static_s, **grav)
            else:
                cal = _cal.six_position(imus, **grav)
        else:
            cal = _cal.multi_position(imus[0] if len(imus) == 1 else imus, window_s=window_s,
                                      min_duration_s=min_static_s, **grav)
    notes = [str(w.message) for w in caught]
    for n in notes:
        typer.echo(f"terranav: warning: {n}", err=True)
    cal.info.setdefault("source", str(config) if config is not None else ", ".join(str(p) for p in csv_files))
    toml = cal.write(out / "calibration.toml")
    png = out / "calibration.png"
    _cal_plot(png, imus, cal, cal.info.get("static_intervals_s"), f"{method} calibration")
    _html_report(out / "calibration.html", f"terranav {method} calibration", png, _cal_sections(cal),
                 notes + [str(cal.info.get("gyro_note", ""))] * bool(cal.info.get("gyro_note")))
    cal.info["files"] = [str(toml), str(png), str(out / "calibration.html")]
    return cal


_LAT = typer.Option(None, "--lat-deg", help="latitude of the calibration site [deg] (for local gravity)")
_H = typer.Option(0.0, "--height-m", help="ellipsoidal height of the site [m]")
_G = typer.Option(None, "--gravity", help="local gravity [m/s^2] (instead of --lat-deg)")
_WIN = typer.Option(1.0, "--window-s", help="moving-variance window for static detection [s]")
_CONFIG = typer.Option(None, "--config", help="read the IMU as this run configuration's [inputs.imu] does "
                                              "(any format, a table's mapping, units and axes) instead of CSV")


@calibrate_app.command("six-position")
def six_position_command(
        csv_files: Optional[List[Path]] = typer.Argument(None, help="one continuous CSV, or six (or more) static "
                                                                   "CSVs (or --config)"),
        out: Path = typer.Option(..., "--out", "-o", help="output folder"),
        lat_deg: Optional[float] = _LAT, height_m: float = _H, gravity: Optional[float] = _G,
        window_s: float = _WIN,
        min_static_s: float = typer.Option(5.0, "--min-static-s", help="minimum static interval [s]"),
        config: Optional[Path] = _CONFIG, quiet: bool = QUIET, as_json: bool = JSON):
    """Six-position accelerometer calibration (bias and scale per axis)."""
    try:
        cal = _run_calibration("six-position", csv_files or [], out, _gravity(lat_deg, height_m, gravity), window_s,
                               min_static_s, config)
    except TerranavError as e:
        _fail(e)
    _print_calibration(cal, quiet, as_json)


@calibrate_app.command("multi-position")
def multi_position_command(
        csv_files: Optional[List[Path]] = typer.Argument(None, help="one continuous CSV, or nine (or more) static "
                                                                   "CSVs (or --config)"),
        out: Path = typer.Option(..., "--out", "-o", help="output folder"),
        lat_deg: Optional[float] = _LAT, height_m: float = _H, gravity: Optional[float] = _G,
        window_s: float = _WIN,
        min_static_s: float = typer.Option(3.0, "--min-static-s", help="minimum static interval [s]"),
        config: Optional[Path] = _CONFIG, quiet: bool = QUIET, as_json: bool = JSON):
    """Multi-position accelerometer calibration (bias, scale, misalignment; >= 9 orientations)."""
    try:
        cal = _run_calibration("multi-position", csv_files or [], out, _gravity(lat_deg, height_m, gravity),
                               window_s, min_static_s, config)
    except TerranavError as e:
        _fail(e)
    _print_calibration(cal, quiet, as_json)


def _print_calibration(cal, quiet: bool, as_json: bool) -> None:
    import json

    files = cal.info.get("files", [])
    if as_json:
        from ..analysis.evaluate import to_jsonable

        typer.echo(json.dumps(to_jsonable({"files": files, "method": cal.method, "accel_bias_mps2": cal.accel_bias,
                                           "accel_matrix": cal.accel_matrix, "gyro_bias_radps": cal.gyro_bias}),
                              indent=2))
    elif not quiet:
        typer.echo(f"wrote {', '.join(files)}")


def run_allan(csv_file: Path | None, out: Path, segment: str = "first", t0: float | None = None,
              t1: float | None = None, min_static_s: float = 1.0, config=None) -> _allan.AllanResult:
    """Library form of ``terranav allan``: analyse, then write imu_noise.toml, allan.png and
    allan.html into ``out``."""
    from ..estimation import allan as _allan
    from ..io.publish import check_out_folder, make_out_folder

    check_out_folder(out)
    imu = _read_imus([csv_file] if csv_file is not None else [], config)[0]
    if segment == "whole":
        res = _allan.analyze(imu)
        res.segment_s = (float(imu.t[0]), float(imu.t[-1]))
    else:
        res = _allan.analyze_static_segment(imu, segment=segment, t0=t0, t1=t1, min_duration_s=min_static_s)
    make_out_folder(out)
    toml = _allan.write_noise_config(res, out / "imu_noise.toml")
    png = _allan.plot_allan(res, out / "allan.png")
    rows = []
    for k, a in res.axes.items():
        gyro = k.startswith("g")
        fN, fB, fK = ((_allan._ARW_DS, _allan._BIG_DS, _allan._RRWG_DS) if gyro else
                      (_allan._VRW_DS, _allan._BIA_DS, _allan._RRWA_DS))
        rows.append([k, f"{_fmt(a.value['N'] * fN)} ({a.status['N']})", f"{_fmt(a.value['B'] * fB)} ({a.status['B']})",
                     f"{_fmt(a.value['K'] * fK)} ({a.status['K']})", f"{_fmt(a.corr_time)} ({a.corr_time_status})"])
    tab = _table(["axis", "random walk [deg/√h | m/s/√h]", "bias instability [deg/h | mg]",
                  "rate random walk [deg/h/√h | m/s/h/√h]", "correlation time [s]"], rows)
    seg = _table(["quantity", "value"], [["segment [s]", f"{res.segment_s[0]:.3f} – {res.segment_s[1]:.3f}"],
                                         ["duration [s]", _fmt(res.duration_s)], ["rate [Hz]", _fmt(res.rate_hz)],
                                         ["longest usable tau T/9 [s]", _fmt(res.tau_max_usable)]])
    _html_report(out / "allan.html", f"terranav Allan deviation: {csv_file or config}", png,
                 [("Segment", seg), ("Noise terms", tab)], res.notes)
    return res


def allan_command(
        csv_file: Optional[Path] = typer.Argument(None, help="IMU CSV (time_s, ax, ay, az, gx, gy, gz), or --config"),
        out: Path = typer.Option(..., "--out", "-o", help="output folder"),
        segment: Literal["first", "longest", "whole"] = typer.Option(
            "first", "--segment", help="static segment: the first or the longest detected, or the whole file"),
        t0: Optional[float] = typer.Option(None, "--t0", help="start of the static segment [s] (overrides detection)"),
        t1: Optional[float] = typer.Option(None, "--t1", help="end of the static segment [s]"),
        min_static_s: float = typer.Option(1.0, "--min-static-s", help="minimum static segment [s]"),
        config: Optional[Path] = _CONFIG, quiet: bool = QUIET, as_json: bool = JSON):
    """Allan deviation of a static recording, noise-term fit, and the IMU noise configuration."""
    import json

    try:
        res = run_allan(csv_file, out, segment, t0, t1, min_static_s, config)
    except TerranavError as e:
        _fail(e)
    files = [str(out / n) for n in ("imu_noise.toml", "allan.png", "allan.html")]
    if as_json:
        typer.echo(json.dumps({"files": files, "segment_s": list(res.segment_s), "duration_s": res.duration_s,
                               "rate_hz": res.rate_hz}, indent=2))
    elif not quiet:
        typer.echo(f"wrote {', '.join(files)}")


if __name__ == "__main__":  # pragma: no cover
    _app = typer.Typer(add_completion=False)
    _app.add_typer(calibrate_app, name="calibrate")
    _app.command("allan")(allan_command)
    _app(sys.argv[1:])
