"""Accuracy of a navigation solution against a reference, exactly as defined in METRICS.md.

The flow is two steps:

1. :func:`compare` puts a solution on the reference's epochs and returns an
   :class:`ErrorSeries` (position, velocity and attitude errors plus the interpolated
   solution sigmas and covariances);
2. :func:`metrics` reduces an :class:`ErrorSeries` to a flat, JSON-ready ``dict``
   (RMSE, max, CEP50/95, attitude RMSE, outage metrics, KITTI-style relative
   translation error, NEES, the GNSS input RMSE and the constant-offset-removed variant).

Everything inside is SI and radians; only the keys of the metrics dict that end in
``_deg`` (or ``_deg_per_m``) carry degrees.

Definitions (METRICS.md)
------------------------
Epochs
    The reference's epochs inside the solution's time span ``[t_sol[0], t_sol[-1]]``.
    A reference epoch is dropped (and counted) when its time stamp is not greater than
    every earlier stamp, or when a time or position is not finite. Solution epochs are
    cleaned the same way (counted separately) before interpolation.
Interpolation
    Solution positions are mapped to the local tangent plane of the first valid reference
    epoch (:func:`terranav.core.earth.lla_to_local_ne`: north and east metres from the radii of
    curvature at that epoch, down = minus the height difference) and interpolated
    linearly, as are velocities and sigmas; attitude is interpolated by quaternion slerp.
Errors
    ``solution - reference``: north/east/down on the tangent plane, ``e_h = hypot(dN, dE)``,
    vertical ``e_v = h_sol - h_ref`` (up positive), NED velocity, and roll/pitch/yaw
    differences wrapped to (-pi, pi].

Covariance conventions (what a solution may carry)
--------------------------------------------------
``Trajectory.std`` (1 sigma, shape (N, 3)):
    ``"pos"`` north/east/down [m]; ``"vel"`` NED [m/s]; ``"att"`` the navigation-frame
    misalignment angles phi_N, phi_E, phi_D [rad] (the error-state filter's attitude
    block, as :meth:`terranav.engine.navigator.Solution.trajectory` writes it); ``"rpy"``
    roll/pitch/yaw sigmas [rad] when a solution states Euler-angle sigmas instead.
    Aliases accepted: ``pos_ned``/``position``, ``vel_ned``/``v_n``/``velocity``,
    ``phi``/``misalignment`` for ``att`` and ``euler`` for ``rpy``.
``Trajectory.extra`` (full covariances, shape (N, 3, 3)):
    ``"cov_pos"`` NED [m^2]; ``"cov_vel"`` NED [(m/s)^2]; ``"cov_att"`` covariance of the
    misalignment vector ``phi`` [rad^2]. A full covariance takes precedence over sigmas.

The misalignment error computed here is ``att_n = rotvec(C_bn_sol C_bn_ref^T)``, i.e.
``C_bn_sol = exp([att_n x]) C_bn_ref``; with the filter's ``C_bn_ins = (I - [phi x]) C_bn_true``
it is ``-phi``, which does not change the NEES. When only misalignment sigmas are given,
the roll/pitch/yaw sigmas shown in the attitude figure are their first-order image
``J P_phi J^T`` with ``J = W(roll, pitch)^-1 C_bn^T`` (W maps Euler-angle rates to body rates).


The implementation is split by concept (this module re-exports all of it, so
``terranav.analysis.evaluate`` keeps every name it had):

* :mod:`terranav.analysis.compare` -- solution against reference: :func:`compare`,
  :class:`ErrorSeries`, :func:`compare_fixes`, :func:`remove_constant_offset`;
* :mod:`terranav.analysis.metrics` -- scalar metrics, the KITTI-style relative error and
  :func:`metrics`;
* :mod:`terranav.analysis.outages` -- outage schedules and per-outage metrics;
* :mod:`terranav.analysis.nees_nis` -- chi-square bounds, NEES, NIS;
* :mod:`terranav.analysis.innovations` -- the filter's innovation log and likelihood;
* :mod:`terranav.io.metrics_json` -- metrics.json, written atomically.
"""

from __future__ import annotations

from .compare import (ErrorSeries, _COV_KEYS, _STD_ALIASES, _interp_cols, _max, _rms, _std_lookup,
                      _unwrap_lon, _valid_rows, compare, compare_fixes, increasing_mask,
                      misalignment_to_euler_jacobian, remove_constant_offset)  # noqa: F401
from .metrics import (KITTI_LENGTHS_M, attitude_metrics, gnss_metrics, metrics, position_metrics,
                      relative_translation_error)  # noqa: F401
from .outages import (_interp_point, outage_intervals, outage_metrics, outage_schedule, parse_outages,
                      split_outage_spec)  # noqa: F401
from .nees_nis import (_nees_metrics, _quad_form, average_nees, chi2_bounds, nees, nis)  # noqa: F401
from .innovations import (FilterLog, FilterLogBuilder, STATE_GROUPS, StateHistory, _DEFAULT_LABELS,
                          _NAV_PREFIXES, _event_names, _from_update_log, innovation_neg2ll,
                          innovation_summary, nis_summary)  # noqa: F401
from ..io.metrics_json import (atomic_write, to_jsonable, write_metrics_json)  # noqa: F401
from ..core.units import RAD2DEG  # noqa: F401  (kept as evaluate.RAD2DEG)

__all__ = [
    "ErrorSeries", "FilterLog", "FilterLogBuilder", "StateHistory", "STATE_GROUPS", "KITTI_LENGTHS_M",
    "compare", "compare_fixes", "metrics", "position_metrics", "attitude_metrics", "gnss_metrics",
    "outage_metrics", "outage_schedule", "outage_intervals", "parse_outages", "split_outage_spec",
    "relative_translation_error", "remove_constant_offset", "misalignment_to_euler_jacobian", "nees", "nis",
    "nis_summary", "innovation_neg2ll", "innovation_summary", "chi2_bounds", "average_nees",
    "write_metrics_json", "atomic_write", "to_jsonable", "increasing_mask",
]
