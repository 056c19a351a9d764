"""The module names of terranav 0.1, kept importable for one release.

terranav 0.2 groups its modules into subpackages (``core``, ``engine``, ``sensors``,
``estimation``, ``analysis``, ``io``, ``experiments``, ``cli``, ``batch``, ``sim``; see the
README's layout map). Code written against 0.1 (``from terranav.navigator import
Navigator``, ``import terranav.evaluate as ev``) keeps working: importing an old name
gives the module at its new place -- the same module object, so attributes, patches and
isinstance checks are shared -- and emits one :class:`DeprecationWarning` naming the new
import. The old names are removed in 0.3 (CHANGELOG.md).
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import warnings

#: old module (under ``terranav.``) -> its place since 0.2
MOVED = {
    "earth": "core.earth", "rotation": "core.rotation", "ins": "core.ins", "errors": "core.errors",
    "kalman": "core.kalman", "units": "core.units", "imu": "core.imu", "types": "core.types",
    "timebase": "core.timebase", "utm": "core.utm", "exceptions": "core.exceptions",
    "filter_config": "core.filter_config",
    "events": "engine.events", "filter_kernel": "engine.filter_kernel", "kernel_layout": "engine.kernel_layout",
    "navigator": "engine.navigator", "streaming": "engine.streaming", "checkpoint": "engine.checkpoint",
    "health": "engine.health", "compile_stage": "engine.compile_stage", "federated": "engine.federated",
    "align": "estimation.align", "timecal": "estimation.timecal", "tuning": "estimation.tuning",
    "_tuning_params": "estimation._tuning_params", "budget": "estimation.budget",
    "calibration": "estimation.calibration", "allan": "estimation.allan", "odometry": "estimation.odometry",
    "local_start": "estimation.local_start",
    "evaluate": "analysis.evaluate", "consistency": "analysis.consistency", "plot": "analysis.plot",
    "report": "analysis.report",
    "dataframes": "io.dataframes",
    "kitti_experiment": "experiments.kitti", "baselines": "experiments.baselines", "demo": "experiments.demo",
    "simulate_drive": "sim.drive",
    "cli_batch": "cli.batch", "cli_budget": "cli.budget", "cli_calibrate": "cli.calibrate",
    "cli_tune": "cli.tune", "_cli_common": "cli._common",
}


class _MovedModuleFinder:
    """``terranav.<old>`` -> ``terranav.<new>`` (the same module object in sys.modules).

    A meta-path finder and loader by their methods (``find_spec``, ``create_module``,
    ``exec_module``): subclassing :mod:`importlib.abc` would import ``importlib.resources``
    on every start of the command line (tens of ms)."""

    def find_spec(self, fullname, path=None, target=None):
        head, _, name = fullname.partition(".")
        if head == "terranav" and name in MOVED:
            return importlib.util.spec_from_loader(fullname, self)
        return None

    def create_module(self, spec):
        return None                           # a placeholder; exec_module replaces it

    def exec_module(self, module):
        old = module.__name__
        new = "terranav." + MOVED[old.partition(".")[2]]
        warnings.warn(f"{old} moved to {new} in terranav 0.2; the old name goes in 0.3", DeprecationWarning,
                      stacklevel=2)
        # the import system returns whatever sys.modules holds under the name after exec
        sys.modules[old] = importlib.import_module(new)


def install() -> None:
    """Put the finder on sys.meta_path once (after the normal finders: a real module wins)."""
    if not any(isinstance(f, _MovedModuleFinder) for f in sys.meta_path):
        sys.meta_path.append(_MovedModuleFinder())
