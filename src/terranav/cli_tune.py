"""``terranav tune``: maximum-likelihood tuning of a run configuration from its own data
(the innovations of the filter; no reference needed; :mod:`terranav.tuning`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import List

import typer

from .tuning import CONFIG_PARAMS

__all__ = ["register", "tune_command"]


def tune_command(
        config: Path = typer.Argument(..., help="TOML run configuration"),
        param: List[str] = typer.Option(..., "--param", "-p",
                                        help="configuration key to tune (repeatable), e.g. imu.accel_bias_mg; "
                                             "tunable: " + ", ".join(CONFIG_PARAMS)),
        out: Path = typer.Option(..., "--out", "-o", help="output folder: tuning.json and tuned_config.toml"),
        max_evaluations: int = typer.Option(200, "--max-evaluations", min=5,
                                            help="optimizer budget (filter runs)"),
        max_factor: float = typer.Option(100.0, "--max-factor", min=1.01,
                                         help="each value is searched within [1/F, F] times its configured value"),
        score: str = typer.Option("gnss", "--score",
                                  help="gnss: the GNSS innovations only (how well the filter predicts the next "
                                       "fix); all: every innovation, valid only when every measurement error is "
                                       "white (not NHC or odometer, whose errors are correlated in time)"),
        quiet: bool = typer.Option(False, "--quiet", "-q", help="print nothing but errors"),
        as_json: bool = typer.Option(False, "--json", help="print the result as JSON")):
    """Tune CONFIG's noise and constraint values by the likelihood of the filter's
    innovations (no reference used): writes OUT/tuning.json and OUT/tuned_config.toml
    (the configuration with the tuned values; run it with `terranav run`)."""
    from .batch.items import _read_toml
    from .batch.studies import _absolute_paths, toml_dumps
    from .cli import _progress, _user_errors
    from .config import load_config
    from .evaluate import atomic_write, to_jsonable, write_metrics_json
    from .tuning import tune_run_config

    with _user_errors():
        cfg = load_config(config)
        source = _absolute_paths(_read_toml(Path(config)), Path(config).resolve().parent)
        with _progress(not (quiet or as_json), f"tune {cfg.run.name}") as cb:
            res, tuned = tune_run_config(cfg, param, source=source, progress=cb, max_evaluations=max_evaluations,
                                         max_factor=max_factor, score=score)
        out.mkdir(parents=True, exist_ok=True)
        result = {"config": str(config), **res.to_dict()}
        write_metrics_json(out / "tuning.json", to_jsonable(result))
        header = (f"tuned by terranav tune from {config} (relative input paths made absolute)\n"
                  f"-2 log L of the innovations {res.neg2ll_start:.2f} -> {res.neg2ll:.2f}; "
                  + "; ".join(f"{k} x{res.factor[k]:.3g}" + ("" if res.identified[k] else " (not identified)")
                              for k in res.params))
        atomic_write(out / "tuned_config.toml", toml_dumps(tuned, header))
    if as_json:
        typer.echo(json.dumps(to_jsonable(result), indent=2))
    elif not quiet:
        typer.echo(res.summary())
        typer.echo(f"  wrote {out / 'tuning.json'} and {out / 'tuned_config.toml'}")


def register(app: typer.Typer) -> None:
    app.command("tune")(tune_command)
