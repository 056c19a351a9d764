"""The registry of aiding-sensor kinds: one line per sensor.

The position of a name in :data:`KINDS` is the sensor's event code in the compiled
loop (the ``ev_type`` of an event row, the ``kind`` of an update-log row). Each name
is a module of :mod:`terranav.sensors` that declares everything else about the sensor
(see :mod:`terranav.sensors` for the contract). This module imports nothing, so that
the sensor modules and the kernel layout (:mod:`terranav.engine.kernel_layout`) can both read
it.

To add a sensor: write ``terranav/sensors/<name>.py``, append ``"<name>"`` here and add
its dispatch line in ``terranav/sensors/dispatch.py``.
"""

KINDS = (
    "gnss_pos",      # GNSS antenna position
    "gnss_vel",      # GNSS antenna velocity
    "odometer",      # wheel speed along the vehicle's x axis (with the NHC rows it carries)
    "nhc",           # non-holonomic constraints alone (no odometer)
    "zupt",          # zero-velocity update at standstill
    "zaru",          # zero angular-rate update at standstill
    "yaw_rate",      # vehicle yaw rate from CAN (steering angle or rear-wheel speeds)
    "magnetometer",  # magnetic heading ([sensors.magnetometer])
)

#: event code of each kind
CODE = {name: i for i, name in enumerate(KINDS)}
#: number of sensor kinds: the size of every per-kind block of the kernel's state
N_KINDS = len(KINDS)
