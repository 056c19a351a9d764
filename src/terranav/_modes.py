"""The run modes, in a module of their own: :data:`terranav.config.MODES` is this tuple,
and the CLI lists them in its help without importing :mod:`terranav.config` (pydantic,
numpy). Import them from :mod:`terranav.config`."""

#: ins | odo | gnss | ins-odo | gnss-ins | gnss-ins-odo (terranav.experiments.kitti's docstring)
MODES = ("ins", "odo", "gnss", "ins-odo", "gnss-ins", "gnss-ins-odo")

#: the IMU presets of terranav.core.imu.IMU_PRESETS (tests/test_cli_conventions.py checks they
#: are the same), the choices of ``terranav simulate --imu`` and ``terranav budget --imu``
IMU_PRESET_NAMES = ("ideal", "navigation", "tactical", "mems", "crossbow_imu440ca", "oxts_rt3003",
                    "l3g4200d_lsm303dlm", "high-end", "medium", "low")
