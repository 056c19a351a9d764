"""The configuration keys ``terranav tune`` can tune (:data:`CONFIG_PARAMS`), in a module
of their own: the CLI lists them in its help without importing :mod:`terranav.estimation.tuning`
(numpy, numba). :mod:`terranav.estimation.tuning` re-exports them.

The keys, the fields they set and their units come from the one table
:data:`terranav.core.units.SETTINGS` (the run configuration converts with it too).
"""

from ..core.units import tunable_keys

#: configuration key (datasheet units) -> the FilterConfig fields it sets (one factor);
#: ``imu.corr_time_h`` is the deprecated spelling of ``imu.corr_time_s``
CONFIG_PARAMS = tunable_keys()
