"""Building blocks of the validated configuration models (pydantic): a strict model base
(unknown keys refused, no NaN or inf anywhere) and bounded numbers that carry their unit
in the error message (``_pos(1e6, "m")``: a finite number in (0, 1e6] m).

Shared by :mod:`terranav.config` and the ``Settings`` of the sensor modules
(:mod:`terranav.sensors.inputs`), so that the sensors do not import the run configuration.
"""

from __future__ import annotations

import math
from typing import Annotated

from pydantic import AfterValidator, BaseModel, ConfigDict, Field

from .exceptions import ConfigError


class _Model(BaseModel):
    # allow_inf_nan=False: no float anywhere in a run configuration may be NaN or inf
    # (the ranged types below check it themselves, with the range in the message)
    model_config = ConfigDict(extra="forbid", validate_assignment=True, allow_inf_nan=False)


def _range_text(lo, hi, lo_open: bool, hi_open: bool, unit: str) -> str:
    left = "(" if lo_open else "["
    right = ")" if hi_open else "]"
    rng = f"{left}{'-inf' if lo is None else f'{lo:g}'}, {'inf' if hi is None else f'{hi:g}'}{right}"
    return f"expected a finite number in {rng}{' ' + unit if unit else ''}"


def _in_range(x: float, lo, hi, lo_open: bool, hi_open: bool) -> bool:
    ok = math.isfinite(x)
    if ok and lo is not None:
        ok = x > lo if lo_open else x >= lo
    if ok and hi is not None:
        ok = x < hi if hi_open else x <= hi
    return ok


def _ranged(lo: float | None, hi: float | None, *, lo_open: bool = False, hi_open: bool = False,
            unit: str = ""):
    """A float type that must be finite and inside [lo, hi] (``lo_open``/``hi_open``: the
    bound excluded); the message states the allowed range."""
    text = _range_text(lo, hi, lo_open, hi_open, unit)

    def check(v: float) -> float:
        if not _in_range(v, lo, hi, lo_open, hi_open):
            raise ValueError(f"{text}, got {v!r}")
        return v

    return Annotated[float, Field(allow_inf_nan=True), AfterValidator(check)]


def check_range(name: str, v, lo: float | None, hi: float | None, *, lo_open: bool = False,
                hi_open: bool = False, unit: str = "") -> float:
    """``v`` as a float if finite and inside [lo, hi] (``lo_open``/``hi_open``: the bound
    excluded); otherwise ConfigError ``"{name}: expected a finite number in (lo, hi] unit,
    got v"`` (for command-line options and API arguments outside the pydantic models)."""
    try:
        x = float(v)
    except (TypeError, ValueError):
        x = math.nan
    if not _in_range(x, lo, hi, lo_open, hi_open):
        raise ConfigError(f"{name}: {_range_text(lo, hi, lo_open, hi_open, unit)}, got {v!r}")
    return x


def _pos(hi: float, unit: str = ""):
    """A finite number in (0, hi]."""
    return _ranged(0.0, hi, lo_open=True, unit=unit)


def _nonneg(hi: float, unit: str = ""):
    """A finite number in [0, hi]."""
    return _ranged(0.0, hi, unit=unit)


def _sym(hi: float, unit: str = ""):
    """A finite number in [-hi, hi]."""
    return _ranged(-hi, hi, unit=unit)
