"""``terranav budget``: which error source limits a GNSS/INS filter, on a simulated drive
(:mod:`terranav.estimation.budget`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import List, Literal

import typer

from .._modes import IMU_PRESET_NAMES
from ._common import user_errors as _user_errors

__all__ = ["register", "budget_command"]


def _parse_outage(text: str):
    from ..core.exceptions import ConfigError

    try:
        a, b = (float(x) for x in text.split(","))
    except ValueError:
        raise ConfigError(f"--outage: expected START,LENGTH in seconds, got {text!r}") from None
    if not (a > 0 and b > 0):
        raise ConfigError(f"--outage: start and length must be positive, got {text!r}")
    return a, b


def _plot(path: Path, budget) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..io._common import atomic_path

    rows = [r for r in budget.rows if r["variance_share"] is not None]
    labels = [r["source"] for r in rows][::-1]
    fig, ax = plt.subplots(figsize=(8.5, 0.45 * len(rows) + 1.6))
    ax.barh(labels, [100 * r["variance_share"] for r in rows][::-1], color="tab:blue")
    for i, r in enumerate(rows[::-1]):
        ax.text(100 * r["variance_share"] + 0.5, i, f"{r['horizontal_rmse_m']:.2f} m", va="center", fontsize=8)
    ax.set_xlabel("share of the horizontal error variance [%]")
    s = budget.settings
    ax.set_title(f"Error budget: {s['imu']} IMU, {s['duration_s']:.0f} s, GNSS {s['gnss_rate_hz']:g} Hz "
                 f"({len(s['seeds'])} seeds; RSS / all = {budget.rss_over_total:.2f})", fontsize=9)
    ax.set_xlim(0, 110)
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path


def budget_command(
        out: Path = typer.Option(..., "--out", "-o", help="output folder: budget.json, budget.md, budget.png"),
        imu: Literal[IMU_PRESET_NAMES] = typer.Option("mems", "--imu", help="IMU preset (terranav.core.imu.IMU_PRESETS)"),
        duration: float = typer.Option(600.0, "--duration", help="length of the simulated drive [s]"),
        imu_rate: float = typer.Option(100.0, "--imu-rate", help="IMU rate [Hz]"),
        gnss_rate: float = typer.Option(1.0, "--gnss-rate", help="GNSS rate [Hz]"),
        gnss_sigma: float = typer.Option(1.5, "--gnss-sigma",
                                         help="GNSS noise per horizontal axis, 1 sigma [m]; twice that vertically"),
        outage: List[str] = typer.Option([], "--outage", help="GNSS outage START,LENGTH [s] (repeatable)"),
        seeds: int = typer.Option(5, "--seeds", min=1, help="realizations per source"),
        trajectory: Path = typer.Option(None, "--trajectory",
                                        help="simulate along this drive instead of the demo drive: a terranav "
                                             "solution CSV (e.g. solution_smoothed.csv of a run); --duration "
                                             "is then ignored"),
        knot_spacing: float = typer.Option(0.5, "--knot-spacing",
                                           help="with --trajectory: spline knot spacing [s] (smooths the samples)"),
        config: Path = typer.Option(None, "--config",
                                    help="take the IMU, the filter, the GNSS noise and the outages from this run "
                                         "configuration (as GNSS/INS; --imu, --gnss-sigma and --outage are then "
                                         "ignored)"),
        quiet: bool = typer.Option(False, "--quiet", "-q", help="print nothing but errors"),
        as_json: bool = typer.Option(False, "--json", help="print the budget as JSON")):
    """Error budget of a GNSS/INS filter on a simulated land-vehicle drive: the same filter
    on data with one error source at a time (each IMU error, the GNSS noise, the initial
    state) and with all of them; the sources' shares of the horizontal error variance."""
    from ..estimation.budget import error_budget
    from ..analysis.evaluate import atomic_write, to_jsonable, write_metrics_json
    from ..core.exceptions import ConfigError

    from ..io.publish import check_out_folder, make_out_folder

    with _user_errors():
        check_out_folder(out)          # before the minutes of simulation, not after
        if not (gnss_sigma > 0):
            raise ConfigError(f"--gnss-sigma: expected a positive number of metres, got {gnss_sigma!r}")
        outs = [_parse_outage(o) for o in outage]
        traj = None
        if trajectory is not None:
            from ..io.writers import read_csv
            from ..sim.from_trajectory import SplineTrajectory

            traj = SplineTrajectory(read_csv(trajectory), knot_spacing_s=knot_spacing)
        kw = dict(model=imu, gnss_sigma_ned=(gnss_sigma, gnss_sigma, 2.0 * gnss_sigma), outages=outs)
        if config is not None:
            from ..estimation.budget import budget_inputs_of_config
            from ..config import load_config
            from ..experiments.kitti import resolve_outages

            cfg = load_config(config)
            kw = budget_inputs_of_config(cfg, gnss_sigma)
            length = traj.duration if traj is not None else duration
            kw["outages"] = [(a, b - a) for a, b in resolve_outages(cfg.outages.spec(), 0.0, length)]
        b = error_budget(duration_s=duration, imu_rate_hz=imu_rate, gnss_rate_hz=gnss_rate, seeds=range(seeds),
                         trajectory=traj, **kw)
        if config is not None:
            b.settings["config"] = str(config)
        if trajectory is not None:
            b.settings["trajectory"] = str(trajectory)
            b.settings["trajectory_fit_residual"] = traj.fit_residual
        make_out_folder(out)
        write_metrics_json(out / "budget.json", to_jsonable(b.to_dict()))
        atomic_write(out / "budget.md", "# terranav error budget\n\n" + b.table() + "\n")
        _plot(out / "budget.png", b)
    if as_json:
        typer.echo(json.dumps(to_jsonable(b.to_dict()), indent=2))
    elif not quiet:
        typer.echo(b.table())
        typer.echo(f"wrote {out / 'budget.json'}, {out / 'budget.md'}, {out / 'budget.png'}")


def register(app: typer.Typer) -> None:
    app.command("budget")(budget_command)
