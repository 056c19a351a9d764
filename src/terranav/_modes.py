"""The run modes, in a module of their own: :data:`terranav.config.MODES` is this tuple,
and the CLI lists them in its help without importing :mod:`terranav.config` (pydantic,
numpy). Import them from :mod:`terranav.config`."""

#: ins | odo | gnss | ins-odo | gnss-ins | gnss-ins-odo (terranav.experiments.kitti's docstring)
MODES = ("ins", "odo", "gnss", "ins-odo", "gnss-ins", "gnss-ins-odo")
