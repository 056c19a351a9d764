"""Command-line interface: ``terranav --help``.

Commands: ``run CONFIG``, ``demo``, ``kitti DRIVE_DIR``, ``evaluate SOLUTION REFERENCE``,
``convert INPUT OUTPUT``, ``simulate``, ``config --example``, ``calibrate``, ``allan``,
``version``.

Errors in the user's input (files, configuration) end with one clear line on stderr and
exit code 2, never a traceback. Long runs show a progress bar on stderr unless ``--quiet``
or ``--json`` (which prints a JSON summary on stdout and nothing else).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Literal, Optional

import typer

from .. import __version__
from ._common import JSON, QUIET, TerranavGroup, apply_conventions, fail, progress_bar, user_errors
from ._trajectories import TRAJECTORY_FORMATS
from ..core.exceptions import TerranavError

# rich_markup_mode=None: click's plain help; typer's rich help imports rich.markdown and
# markdown_it (0.3-0.4 s), most of what `terranav --help` would cost
app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False, cls=TerranavGroup,
                  rich_markup_mode=None, help="terranav: GNSS/INS/odometry navigation for land vehicles.")

from .._modes import IMU_PRESET_NAMES, MODES as KITTI_MODES  # noqa: E402  (= terranav.config.MODES, core.imu's
#                                                                  presets, without importing pydantic or numpy)


def _print_version(value: bool):
    if value:
        typer.echo(__version__)
        raise typer.Exit()


@app.callback()
def _root(version: bool = typer.Option(False, "--version", callback=_print_version, is_eager=True,
                                       help="print the terranav version and exit")):
    """terranav: GNSS/INS/odometry navigation for land vehicles."""


def _mount_subcommands() -> None:
    from .calibrate import allan_command, calibrate_app

    app.add_typer(calibrate_app, name="calibrate", help="IMU calibration: six-position, multi-position.")
    app.command("allan")(allan_command)
    # further command groups register themselves here (e.g. batch: ``cli_batch.register(app)``)
    from .batch import register as register_batch
    register_batch(app)
    from .tune import register as register_tune
    register_tune(app)
    from .budget import register as register_budget
    register_budget(app)


# the error exit and the progress bar live in _cli_common (shared with the sub-command
# modules, which would otherwise import this module back)
_fail = fail
_user_errors = user_errors
_progress = progress_bar


def _print_summary(summary: dict, as_json: bool, quiet: bool, lines=None):
    if as_json:
        from ..analysis.evaluate import to_jsonable
        typer.echo(json.dumps(to_jsonable(summary), indent=2))
        return
    if quiet:
        return
    for ln in (lines if lines is not None else _summary_lines(summary)):
        typer.echo(ln)


def _summary_lines(s: dict):
    out = []
    labels = [("horizontal_rmse_m", "horizontal RMSE", "m"), ("horizontal_max_m", "horizontal max", "m"),
              ("cep95_m", "CEP95", "m"), ("vertical_rmse_m", "vertical RMSE", "m"),
              ("yaw_rmse_deg", "yaw RMSE", "deg"), ("gnss_horizontal_rmse_m", "GNSS input horizontal RMSE", "m"),
              ("outage_horizontal_error_max_rms_m", "outages: RMS of max horizontal error", "m"),
              ("smoothed_horizontal_rmse_m", "smoothed horizontal RMSE", "m"),
              ("innovation_neg2ll_gnss", "GNSS innovations: -2 log L (no reference needed; terranav tune's score)",
               "")]
    head = f"{s.get('run', s.get('mode', 'run'))}: {s.get('mode', '')}, {s.get('imu_samples', 0)} IMU samples, " \
           f"{s.get('wall_time_s', 0):.1f} s"
    out.append(head)
    for k, lab, unit in labels:
        if s.get(k) is not None:
            out.append(f"  {lab}: {s[k]:.3f} {unit}")
    to = s.get("time_offset")
    if isinstance(to, dict) and to.get("offset_s") is not None:
        sd = to.get("std_s")
        out.append(f"  IMU time offset (estimated, removed): {1e3 * to['offset_s']:+.1f}"
                   + (f" +- {1e3 * sd:.1f}" if sd is not None else "") + " ms")
    if s.get("consistency"):
        out.append(f"  {s['consistency']}")
    if s.get("reinit_gnss") is not None:
        out.append(f"  re-initializations from GNSS: {s['reinit_gnss']}; untrusted epochs: "
                   f"{s.get('untrusted_epochs', 0)} of {s.get('imu_samples', 0)}")
    for w in s.get("warnings") or []:
        out.append(f"  warning: {w}")
    if "output" in s:
        out.append(f"  output: {s['output']} ({', '.join(s.get('files', []))})")
    return out


def _check_inputs(cfg) -> list[str]:
    """What ``--check`` verifies beyond the configuration's keys: every input file or folder
    exists, and a table's mapped columns are in its header (InputError, one line). Returns
    one line per input checked."""
    from ..config import table_spec
    from ..core.exceptions import InputError

    done = []
    for stream in ("imu", "gnss", "odometer", "reference"):
        spec = getattr(cfg.inputs, stream)
        if spec is None or spec.format == "simulate":
            continue
        path = cfg.path_of(stream)
        if path is None or not path.exists():
            raise InputError(f"inputs.{stream}.path: file or folder not found", str(path))
        if spec.format == "table":
            from ..io.table import check_columns    # here: pandas and numpy only for a table (0.3-0.5 s)

            check_columns(path, table_spec(stream, spec.table))
        done.append(f"  inputs.{stream}: {spec.format} {path}")
    cal = cfg.imu_calibration_path()
    if cal is not None:
        from ..estimation.calibration import load_calibration

        load_calibration(cal)
        done.append(f"  imu.calibration_file: {cal}")
    noise = cfg.imu_noise_path()
    if noise is not None:
        cfg.imu_noise()                      # reads and checks the file
        done.append(f"  imu.noise_file: {noise}")
    return done


# ------------------------------------------------------------------------------ commands
@app.command()
def version(quiet: bool = QUIET, as_json: bool = JSON):
    """Print the terranav version."""
    _print_summary({"version": __version__}, as_json, quiet, [__version__])


@app.command()
def run(config: Path = typer.Argument(..., help="TOML run configuration (see `terranav config --example`)"),
        out: Optional[Path] = typer.Option(None, "--out", "-o",
                                           help="output folder (default: ./terranav-<run.name>, the name "
                                                "reduced to letters, digits, '.', '_' and '-')"),
        check: bool = typer.Option(False, "--check", help="only validate the configuration"),
        quiet: bool = typer.Option(False, "--quiet", "-q", help="print nothing but errors"),
        as_json: bool = typer.Option(False, "--json", help="print a JSON summary")):
    """Run the experiment described by CONFIG: writes solution.csv, metrics.json (accuracy
    with a reference; the filter's innovation self-assessment always), report.html and the
    figures as PNG into OUT."""
    from ..config import load_config

    with _user_errors():
        cfg = load_config(config)
        if check:
            inputs = _check_inputs(cfg)
            _print_summary({"config": str(config), "valid": True, "mode": cfg.run.mode}, as_json, quiet,
                           [f"{config}: valid ({cfg.run.mode})"] + inputs)
            return
        from ..pipeline import run_config

        from ..io.publish import safe_name

        # run.name is free text: only a sanitised form names the default folder (no "../")
        out_dir = out if out is not None else Path(f"terranav-{safe_name(cfg.run.name)}")
        with _progress(not (quiet or as_json), cfg.run.name) as cb:
            res = run_config(cfg, out_dir, progress=cb)
    _print_summary(res.summary, as_json, quiet)


@app.command()
def kitti(drive_dir: Path = typer.Argument(..., help="KITTI raw drive folder (with oxts/), its oxts folder or zip"),
          out: Path = typer.Option(..., "--out", "-o", help="output folder"),
          mode: Literal[KITTI_MODES] = typer.Option("gnss-ins-odo", "--mode", help="what is fused"),
          gnss_rate: float = typer.Option(1.0, "--gnss-rate", help="simulated GNSS rate [Hz]"),
          gnss_sigma: float = typer.Option(3.0, "--gnss-sigma",
                                           help="simulated GNSS noise, 1 sigma per horizontal axis [m]; "
                                                "vertical 5/3 of it"),
          odometer_scale_error: float = typer.Option(0.005, "--odometer-scale-error",
                                                     help="scale error of the simulated odometer (0.005 = 0.5 %)"),
          outages: str = typer.Option("", "--outages",
                                      help="GNSS outages: every=180,length=60,first=30 or start:length,... "
                                           "(seconds after the first sample); empty: none"),
          init: Literal["reference", "self"] = typer.Option("reference", "--init",
                                                            help="initial state: the reference's, or self-aligned"),
          seed: int = typer.Option(0, "--seed", help="seed of the simulated measurements"),
          smoother: bool = typer.Option(False, "--smoother", help="also run the RTS smoother"),
          time_offset: str = typer.Option("estimate", "--time-offset",
                                          help="IMU latency to remove (seconds), 'estimate' (the default: "
                                               "estimated from the data and reported), or 0 for none"),
          no_report: bool = typer.Option(False, "--no-report", help="skip report.html and the figures"),
          quiet: bool = typer.Option(False, "--quiet", "-q", help="print nothing but errors"),
          as_json: bool = typer.Option(False, "--json", help="print the metrics as JSON")):
    """The thesis' KITTI experiment in one command: GNSS and odometer simulated from the
    OXTS reference, fused with the real OXTS IMU, scored against the reference. The run is
    `terranav run` on the shipped KITTI configuration (examples/kitti_0042_highway.toml)
    with DRIVE_DIR as IMU and reference and these options in place of its fields."""
    from ..config import MAX_SIM_GNSS_RATE_HZ, check_range
    from ..core.exceptions import ConfigError

    with _user_errors():
        check_range("--gnss-rate", gnss_rate, 0.0, MAX_SIM_GNSS_RATE_HZ, lo_open=True, unit="Hz")
        check_range("--gnss-sigma", gnss_sigma, 0.0, 1e6, lo_open=True, unit="m")
        check_range("--odometer-scale-error", odometer_scale_error, -0.5, 0.5, lo_open=True, hi_open=True)
        from ..experiments.kitti import kitti_run_config
        from ..pipeline import run_config
        if mode not in KITTI_MODES:
            raise ConfigError(f"--mode: expected one of {', '.join(KITTI_MODES)}, got {mode!r}")
        if init not in ("reference", "self"):
            raise ConfigError(f"--init: expected reference or self, got {init!r}")
        to = None
        if time_offset and time_offset.strip() not in ("0", "0.0", "none"):
            if time_offset == "estimate":
                to = "estimate"
            else:
                try:
                    to = float(time_offset)
                except ValueError:
                    raise ConfigError(f"--time-offset: expected seconds or 'estimate', got {time_offset!r}") from None
                check_range("--time-offset", to, -10.0, 10.0, unit="s")
        cfg = kitti_run_config(drive_dir, mode=mode, gnss_rate=gnss_rate, gnss_sigma=gnss_sigma,
                               odometer_scale_error=odometer_scale_error, outages=outages or None, init=init,
                               seed=seed, smoother=smoother, time_offset=to, write_report=not no_report)
        with _progress(not (quiet or as_json), f"KITTI {mode}") as cb:
            res = run_config(cfg, out, progress=cb)
    if as_json:
        m = dict(res.metrics)
        m["dataset"] = str(drive_dir)
        typer.echo(json.dumps(m, indent=2))
        return
    summary = dict(res.summary)
    summary["run"] = f"KITTI {Path(drive_dir).name}"
    _print_summary(summary, False, quiet)


def _read_trajectory(path: Path, fmt: str):
    """A solution or reference trajectory from a file in one of the known formats."""
    from ._trajectories import read_trajectory

    return read_trajectory(path, fmt)


@app.command()
def evaluate(solution: Path = typer.Argument(..., help="solution (solution.csv written by terranav, or another format)"),
             reference: Path = typer.Argument(..., help="reference trajectory"),
             out: Optional[Path] = typer.Option(None, "--out", "-o",
                                                help="also write metrics.json and report.html here"),
             solution_format: Literal[TRAJECTORY_FORMATS] = typer.Option("auto", "--solution-format",
                                                                          help="format of SOLUTION"),
             reference_format: Literal[TRAJECTORY_FORMATS] = typer.Option("auto", "--reference-format",
                                                                           help="format of REFERENCE"),
             outages: str = typer.Option("", "--outages", help="outages to score (as for `terranav kitti`)"),
             lever_arm: str = typer.Option("", "--lever-arm",
                                           help="reference point relative to the solution's, body x,y,z [m]"),
             quiet: bool = typer.Option(False, "--quiet", "-q", help="print nothing but errors"),
             as_json: bool = typer.Option(False, "--json", help="print the metrics as JSON")):
    """Score SOLUTION against REFERENCE with the METRICS.md definitions (the solution is
    interpolated to the reference epochs inside its span)."""
    from ..analysis.evaluate import compare, metrics, to_jsonable, write_metrics_json
    from ..core.exceptions import ConfigError
    from ..experiments.kitti import resolve_outages

    with _user_errors():
        if out is not None:
            from ..io.publish import check_out_folder

            check_out_folder(out)
        from ._trajectories import on_common_clock

        # a .nav (GPS week + seconds of week) against UNIX time: compared in UNIX time
        sol, ref = on_common_clock(_read_trajectory(solution, solution_format),
                                   _read_trajectory(reference, reference_format))
        la = None
        if lever_arm:
            try:
                la = [float(x) for x in lever_arm.split(",")]
                assert len(la) == 3
            except (ValueError, AssertionError):
                raise ConfigError(f"--lever-arm: expected three numbers x,y,z in metres, got {lever_arm!r}") from None
        out_list = resolve_outages(outages or None, float(sol.t[0]), float(sol.t[-1]))
        try:
            err = compare(sol, ref, la, name=Path(solution).name)
        except ValueError as exc:
            raise ConfigError(f"cannot compare {solution} with {reference}: {exc}") from None
        m = to_jsonable(metrics(err, outages=out_list or None))
        if out is not None:
            from ..io.publish import make_out_folder

            make_out_folder(out)         # a file there: one line, not a FileExistsError
            write_metrics_json(Path(out) / "metrics.json", m)
            from ..analysis.report import RunInfo, write_report
            write_report(Path(out) / "report.html",
                         RunInfo(title=f"Evaluation of {solution.name}", reference=f"{reference} ({ref.source})",
                                 simulated="not known to terranav evaluate (the solution was computed elsewhere)"),
                         ref, {Path(solution).name: sol}, outages=out_list, lever_arm_b=la)
    if as_json:
        typer.echo(json.dumps(m, indent=2))
    elif not quiet:
        s = {k: m.get(k) for k in ("horizontal_rmse_m", "horizontal_max_m", "cep95_m", "vertical_rmse_m",
                                    "yaw_rmse_deg", "outage_horizontal_error_max_rms_m")}
        typer.echo(f"{solution} vs {reference}: {m['epochs']} epochs, {m['duration_s']:.1f} s, "
                   f"{m['distance_m']:.0f} m")
        for k, v in s.items():
            if v is not None:
                typer.echo(f"  {k}: {v:.3f}")
        if m.get("relative_translation_error_percent") is not None:
            typer.echo(f"  relative_translation_error_percent: {m['relative_translation_error_percent']:.3f}")


@app.command()
def convert(input: Path = typer.Argument(..., help="trajectory: solution.csv, KITTI drive, comma2k19/CPET pose, "
                                                   "KF-GINS .nav"),
            output: Path = typer.Argument(..., help="output file: .csv, .parquet, .kml, .geojson, .nav (KF-GINS), "
                                                    ".tum or .kitti (poses in ENU of the first epoch), .db3 or .mcap "
                                                    "(a ROS 2 bag folder named OUTPUT without its suffix)"),
            input_format: Literal[TRAJECTORY_FORMATS] = typer.Option("auto", "--format", help="format of INPUT"),
            quiet: bool = QUIET, as_json: bool = JSON):
    """Convert a trajectory between formats (the output format from OUTPUT's suffix)."""
    from ..io import kfgins
    from ..io.writers import write_solution

    with _user_errors():
        traj = _read_trajectory(input, input_format)
        from ..io.publish import make_out_folder

        make_out_folder(output.parent)      # a missing folder is created; a file in the way: one line
        suffix = output.suffix.lower()
        if suffix == ".nav":
            kfgins.write_nav(output, traj)
        elif suffix in (".db3", ".mcap"):      # ROS 2: a bag folder holding <name>.db3 / <name>.mcap
            from ..io.ros2bag import write_ros2_bag

            output = write_ros2_bag(output.with_suffix(""), traj, storage="sqlite3" if suffix == ".db3" else "mcap")
        elif suffix in (".tum", ".kitti"):
            from ..io import posefiles

            (posefiles.write_tum if suffix == ".tum" else posefiles.write_kitti_poses)(output, traj)
        else:
            write_solution(output, traj)
    _print_summary({"input": str(input), "output": str(output), "epochs": len(traj)}, as_json, quiet,
                   [f"{input} -> {output} ({len(traj)} epochs)"])


@app.command()
def simulate(out: Path = typer.Option(..., "--out", "-o", help="output folder"),
             duration: float = typer.Option(600.0, "--duration", help="length of the drive [s]"),
             imu_grade: Literal[IMU_PRESET_NAMES] = typer.Option("mems", "--imu", help="IMU preset"),
             imu_rate: float = typer.Option(100.0, "--imu-rate", help="IMU rate [Hz]"),
             gnss_rate: float = typer.Option(1.0, "--gnss-rate", help="GNSS rate [Hz]"),
             gnss_sigma: float = typer.Option(1.0, "--gnss-sigma", help="GNSS noise per axis, 1 sigma [m]"),
             seed: int = typer.Option(0, "--seed", help="random seed"),
             quiet: bool = typer.Option(False, "--quiet", "-q", help="print nothing but errors"),
             as_json: bool = typer.Option(False, "--json", help="print a JSON summary")):
    """Simulate a land-vehicle drive with known truth: writes imu.txt, gnss.txt and truth.nav
    (KF-GINS text formats) and config.toml, which `terranav run` runs as is."""
    from ..sim.drive import simulate_drive

    with _user_errors():
        res = simulate_drive(out, duration=duration, imu_grade=imu_grade, imu_rate=imu_rate, gnss_rate=gnss_rate,
                             gnss_sigma=gnss_sigma, seed=seed)
    _print_summary(res, as_json, quiet, [f"simulated {res['duration_s']:.0f} s ({res['distance_m']:.0f} m) into "
                                         f"{out}: {', '.join(res['files'])}; run it with: terranav run "
                                         f"{Path(out) / 'config.toml'}"])


@app.command("config")
def config_cmd(example: bool = typer.Option(False, "--example", help="print a complete, commented example"),
               check: Optional[Path] = typer.Option(None, "--check", help="validate a configuration file"),
               quiet: bool = QUIET, as_json: bool = JSON):
    """Print an example run configuration (it runs as printed: its inputs are the packaged
    comma2k19 sample), or validate one (the keys, the input files and a table's columns)."""
    from ..config import example_config, load_config

    if example:
        text = example_config()
        if as_json:
            typer.echo(json.dumps({"example": text}))
        else:
            typer.echo(text, nl=False)      # the file itself: --quiet does not silence it
        return
    if check is not None:
        with _user_errors():
            cfg = load_config(check)
            inputs = _check_inputs(cfg)
        _print_summary({"config": str(check), "valid": True, "mode": cfg.run.mode}, as_json, quiet,
                       [f"{check}: valid ({cfg.run.mode})"] + inputs)
        return
    _fail("terranav config: give --example or --check FILE")


@app.command()
def demo(out: Path = typer.Option(Path("terranav-demo"), "--out", help="output folder"),
         seconds: float = typer.Option(30.0, help="length of the free-inertial (INS-only) part [s]"),
         quiet: bool = typer.Option(False, "--quiet", "-q", help="print nothing but errors"),
         as_json: bool = typer.Option(False, "--json", help="print a JSON summary")):
    """Run the demo on the packaged real comma2k19 sample (phone IMU, u-blox GNSS, CAN
    speed): INS-only drift over the first SECONDS, then the full GNSS/INS/odometry filter
    (odometer + non-holonomic constraints) with a 30 s GNSS outage; writes plots,
    solution.csv, metrics.json and report.html into OUT."""
    from ..experiments.demo import run_fusion_demo, run_ins_demo
    from ..io.publish import output_folder

    with _user_errors():
        # both parts are written into one staging folder and published together as OUT
        with output_folder(out, command="terranav demo") as stage, _progress(not (quiet or as_json), "demo") as cb:
            if cb:
                cb("INS only", 0.05)
            ins_res = run_ins_demo(stage.path, seconds=seconds)
            if cb:
                from ..engine.compile_stage import STAGE, needs_compiling
                cb(f"GNSS/INS/odometry, {STAGE}" if needs_compiling() else "GNSS/INS/odometry", 0.3)
            fus = run_fusion_demo(stage.path)
        for d in (ins_res, fus):
            for k in ("png", "solution_csv", "report"):
                if isinstance(d.get(k), str):
                    d[k] = str(stage.final(d[k]))
    keys = ("horizontal_rmse_m", "horizontal_max_m", "cep95_m", "yaw_rmse_deg", "outage_horizontal_error_max_rms_m")
    summary = {"ins_only": {k: v for k, v in ins_res.items() if not isinstance(v, list)},
               "fusion": {name: {k: m.get(k) for k in keys if k in m} for name, m in fus["metrics"].items()},
               "wall_time_s": fus["wall_time_s"], "report": fus["report"]}
    if as_json:
        from ..analysis.evaluate import to_jsonable
        typer.echo(json.dumps(to_jsonable(summary), indent=2))
    elif not quiet:
        r = ins_res
        typer.echo(f"INS only, {r['seconds']:.0f} s on the phone IMU: horizontal drift "
                   f"{r['final_horizontal_drift_m']:.1f} m ({r['drift_percent_of_distance']:.1f} % of "
                   f"{r['distance_m']:.0f} m) -> {r['png']}")
        for name, m in summary["fusion"].items():
            typer.echo(f"{name}: " + ", ".join(f"{k} {v:.3f}" for k, v in m.items() if v is not None))
        typer.echo(f"report: {fus['report']}")


def _tidy_help(typer_app: typer.Typer) -> None:
    """Command help from docstrings as paragraphs: rich keeps every source line break, so
    the single line breaks of a wrapped docstring are joined (blank lines are kept)."""
    import inspect
    import re

    for info in typer_app.registered_commands:
        doc = info.help or (info.callback.__doc__ if info.callback else None)
        if doc:
            info.help = re.sub(r"(?<!\n)\n(?!\n)", " ", inspect.cleandoc(doc))
    for group in typer_app.registered_groups:
        if group.typer_instance is not None:
            _tidy_help(group.typer_instance)


_mount_subcommands()
_tidy_help(app)
apply_conventions(app)


def main():  # pragma: no cover
    try:
        app()
    except TerranavError as exc:
        typer.echo(f"terranav: error: {exc}", err=True)
        sys.exit(2)
