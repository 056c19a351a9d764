"""``terranav tune``: maximum-likelihood tuning of a run configuration from its own data
(the innovations of the filter; no reference needed; :mod:`terranav.estimation.tuning`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import List, Literal

import typer

from ._common import progress_bar as _progress
from ._common import user_errors as _user_errors
from ..estimation._tuning_params import CONFIG_PARAMS

__all__ = ["register", "tune_command"]


def tune_command(
        config: List[Path] = typer.Argument(..., help="TOML run configuration(s); several are tuned jointly "
                                                       "(one factor per key for all)"),
        param: List[str] = typer.Option(..., "--param", "-p",
                                        help="configuration key to tune (repeatable), e.g. imu.accel_bias_mg; "
                                             "tunable: " + ", ".join(CONFIG_PARAMS)),
        out: Path = typer.Option(..., "--out", "-o", help="output folder: tuning.json and tuned_config.toml"),
        max_evaluations: int = typer.Option(200, "--max-evaluations", min=5,
                                            help="optimizer budget (filter runs)"),
        max_factor: float = typer.Option(100.0, "--max-factor", min=1.01,
                                         help="each value is searched within [1/F, F] times its configured value"),
        score: Literal["gnss", "all"] = typer.Option("gnss", "--score",
                                  help="gnss: the GNSS innovations only (how well the filter predicts the next "
                                       "fix); all: every innovation, valid only when every measurement error is "
                                       "white (not NHC or odometer, whose errors are correlated in time)"),
        keep_unidentified: bool = typer.Option(False, "--keep-unidentified",
                                               help="one joint fit, writing every factor (default: parameters the "
                                                    "data cannot identify are kept at their configured values and "
                                                    "the others fitted again)"),
        quiet: bool = typer.Option(False, "--quiet", "-q", help="print nothing but errors"),
        as_json: bool = typer.Option(False, "--json", help="print the result as JSON")):
    """Tune CONFIG's noise and constraint values by the likelihood of the filter's
    innovations (no reference used): writes OUT/tuning.json and OUT/tuned_config.toml
    (the configuration with the tuned values; run it with `terranav run`). With several
    configurations (e.g. several drives of one vehicle) the factors are fitted jointly and
    OUT/tuned_<run.name>.toml is written for each."""
    from ..batch.items import _read_toml
    from ..batch.studies import _absolute_paths, toml_dumps
    from ..config import load_config
    from ..analysis.evaluate import atomic_write, to_jsonable, write_metrics_json
    from ..core.exceptions import ConfigError
    from ..estimation.tuning import tune_run_config

    from ..io.publish import check_out_folder, make_out_folder, safe_name

    with _user_errors():
        check_out_folder(out)
        cfgs = [load_config(c) for c in config]
        names = [safe_name(c.run.name) for c in cfgs]      # they name files: no "../"
        if len(set(names)) != len(names):
            raise ConfigError(f"the configurations need different run.name values to name their outputs, got "
                              f"{', '.join(names)}")
        sources = [_absolute_paths(_read_toml(Path(c)), Path(c).resolve().parent) for c in config]
        many = len(cfgs) > 1
        with _progress(not (quiet or as_json), f"tune {', '.join(names)}") as cb:
            res, tuned = tune_run_config(cfgs if many else cfgs[0], param, source=sources if many else sources[0],
                                         progress=cb, max_evaluations=max_evaluations, max_factor=max_factor,
                                         score=score, refit=not keep_unidentified, progress_fit=cb)
        make_out_folder(out)
        result = {"config": [str(c) for c in config] if many else str(config[0]), **res.to_dict()}
        write_metrics_json(out / "tuning.json", to_jsonable(result))
        written = []
        for c, cfg, data in zip(config, cfgs, tuned if many else [tuned]):
            header = (f"tuned by terranav tune from {c} (relative input paths made absolute)"
                      + (f", jointly with {len(cfgs) - 1} more configuration(s)" if many else "") + "\n"
                      f"-2 log L of the innovations ({res.info.get('score')}) {res.neg2ll_start:.2f} -> "
                      f"{res.neg2ll:.2f}; "
                      + "; ".join(f"{k} x{res.factor[k]:.3g}" + ("" if res.identified[k] else " (not identified)")
                                  for k in res.params))
            p = out / (f"tuned_{safe_name(cfg.run.name)}.toml" if many else "tuned_config.toml")
            atomic_write(p, toml_dumps(data, header))
            written.append(p)
    if as_json:
        typer.echo(json.dumps(to_jsonable(result), indent=2))
    elif not quiet:
        typer.echo(res.summary())
        typer.echo(f"  wrote {out / 'tuning.json'} and {', '.join(str(p) for p in written)}")


def register(app: typer.Typer) -> None:
    app.command("tune")(tune_command)
