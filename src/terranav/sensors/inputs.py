"""Configuration and input streams of the sensors that bring their own data
(``[sensors.<name>]`` sections of a run configuration).

A sensor module that reads a stream of its own declares ``Settings`` (a subclass of
:class:`SensorSettings`: where the data come from and the sensor's filter settings, units
in the key names) and ``read(settings, path) -> (SensorStream, report)``. The run
configuration validates each ``[sensors.<name>]`` section with the module's ``Settings``
(:func:`validate_sections`), the pipeline reads the streams (:func:`load_streams`) and
hands them to :meth:`terranav.engine.navigator.Navigator.run` (``aiding=``), where the module's
``events(ctx)`` finds them as ``ctx.stream(name)`` and ``ctx.settings[name]``.

This module does not import numba; the sensor modules (which do) are imported only when
a configuration has a ``[sensors]`` section.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..core.validation import _Model, _sym
from .registry import KINDS


class SensorSettings(_Model):
    """Keys every ``[sensors.<name>]`` section has."""

    #: reader of the stream (one the sensor module lists in ``FORMATS``)
    format: str
    #: file (relative paths are relative to the configuration file)
    path: str
    #: the sensor's stamps minus IMU time [s] (subtracted from every stamp)
    time_offset_s: _sym(10.0, "s") = 0.0


@dataclass
class SensorStream:
    """Samples of one aiding sensor: times [s] and named value columns (SI units, named
    with their unit)."""

    t: np.ndarray
    values: dict = field(default_factory=dict)
    source: str = ""
    time_base: str = ""

    def __len__(self) -> int:
        return len(self.t)

    def crop(self, t0: float, t1: float) -> "SensorStream":
        """The samples with ``t0 <= t <= t1``."""
        m = (self.t >= t0) & (self.t <= t1)
        return SensorStream(self.t[m], {k: v[m] for k, v in self.values.items()}, self.source, self.time_base)


@dataclass
class SensorInput:
    """A sensor's stream with its validated settings (what ``Navigator.run(aiding=)`` takes)."""

    stream: SensorStream
    settings: SensorSettings


def _module(name: str):
    from .dispatch import by_name

    if name not in KINDS:
        raise ValueError(f"[sensors.{name}]: no such sensor (registered: {', '.join(KINDS)})")
    mod = by_name(name)
    if not hasattr(mod, "Settings"):
        with_input = [k for k in KINDS if hasattr(by_name(k), "Settings")]
        raise ValueError(f"[sensors.{name}]: this sensor takes no input section (sensors with one: "
                         f"{', '.join(with_input) or 'none'})")
    return mod


def validate_sections(raw: dict) -> dict:
    """``{name: Settings}`` from the raw ``[sensors]`` table (ValueError naming the section
    and key on a problem)."""
    from pydantic import ValidationError

    from ..config import config_error_message

    if not isinstance(raw, dict):
        raise ValueError("[sensors] must be a table of [sensors.<name>] sections")
    out = {}
    for name, section in raw.items():
        mod = _module(name)
        if isinstance(section, mod.Settings):
            out[name] = section
            continue
        try:
            st = mod.Settings.model_validate(section)
        except ValidationError as exc:
            raise ValueError(config_error_message(exc, f"[sensors.{name}]", mod.Settings)) from None
        if st.format not in mod.FORMATS:
            raise ValueError(f"[sensors.{name}]: key 'format': expected one of {', '.join(mod.FORMATS)}, "
                             f"got {st.format!r}")
        out[name] = st
    return out


def load_streams(sections: dict, base_dir) -> tuple[dict, dict]:
    """Read every configured sensor stream: ``({name: SensorInput}, {name: report})``."""
    streams, reports = {}, {}
    for name, st in sections.items():
        p = Path(st.path).expanduser()
        p = p if p.is_absolute() else Path(base_dir) / p
        stream, rep = _module(name).read(st, p)
        if st.time_offset_s:
            stream = SensorStream(stream.t - st.time_offset_s, stream.values, stream.source, stream.time_base)
        streams[name] = SensorInput(stream, st)
        reports[name] = rep
    return streams, reports


def paths(sections: dict, base_dir) -> list:
    """The input files of the sections (protected from being overwritten by outputs)."""
    out = []
    for st in sections.values():
        p = Path(st.path).expanduser()
        out.append(p if p.is_absolute() else Path(base_dir) / p)
    return out
