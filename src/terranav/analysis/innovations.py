"""The filter's own record: state histories, the per-update innovation log
(:class:`FilterLog`), and the innovation likelihood and NIS summaries computed from it
(no reference needed)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .nees_nis import chi2_bounds, nis


# --------------------------------------------------------------------------------------
# filter logs
# --------------------------------------------------------------------------------------
@dataclass
class StateHistory:
    """History of one estimated state group, e.g. gyro biases or the odometer scale factor.

    Attributes
    ----------
    t : ndarray (K,)
        Times [s].
    value : ndarray (K, n)
        Estimates in SI units (a 1-D array is taken as one component).
    std : ndarray (K, n) or None
        1-sigma.
    unit : str
        SI unit of ``value``: ``"rad/s"`` (displayed in deg/h), ``"m/s^2"`` (mg), ``"rad"``
        (deg), ``"1"`` (dimensionless, displayed in %), ``"m"``, ``"m/s"`` or anything else
        (shown as is).
    labels : list of str or None
        Component names, e.g. ``["x", "y", "z"]``.
    """

    t: np.ndarray
    value: np.ndarray
    std: np.ndarray | None = None
    unit: str = ""
    labels: list | None = None

    def __post_init__(self):
        self.t = np.asarray(self.t, dtype=float)
        self.value = np.asarray(self.value, dtype=float)
        if self.value.ndim == 1:
            self.value = self.value[:, None]
        if self.std is not None:
            self.std = np.asarray(self.std, dtype=float).reshape(self.value.shape)
        if len(self.value) != len(self.t):
            raise ValueError(f"state history: {len(self.value)} values for {len(self.t)} times")
        if self.labels is None:
            n = self.value.shape[1]
            self.labels = ["x", "y", "z"][:n] if n <= 3 and n > 1 else [str(k) for k in range(n)]


@dataclass
class FilterLog:
    """What a filter did: every measurement update and the history of its sensor-error states.

    Innovation records are flat arrays, one row per update (any measurement type):

    Attributes
    ----------
    t : ndarray (K,)
        Update times [s].
    kind : ndarray (K,) of str
        Measurement type, e.g. ``"gnss_pos"``, ``"gnss_vel"``, ``"odometer"``, ``"nhc"``, ``"zupt"``.
    innovation : ndarray (K, m)
        Innovation ``z - h(x)`` (SI); rows of types with fewer than ``m`` components are NaN-padded.
    innovation_var : ndarray (K, m)
        Diagonal of the innovation covariance ``S`` (same padding).
    nis : ndarray (K,)
        ``nu^T S^-1 nu`` with the full ``S`` (the filter's value; NaN when not computed).
    accepted : ndarray (K,) of bool
        ``False`` when the update was rejected (gating).
    labels : dict
        Optional component names per type, e.g. ``{"gnss_pos": ["N", "E", "D"]}``.
    states : dict of str -> StateHistory
        E.g. ``{"gyro_bias": ..., "accel_bias": ..., "odometer_scale": ..., "mounting": ...}``.
    name : str
        Label (the solution it belongs to).
    """

    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    kind: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=str))
    innovation: np.ndarray = field(default_factory=lambda: np.zeros((0, 1)))
    innovation_var: np.ndarray = field(default_factory=lambda: np.zeros((0, 1)))
    nis: np.ndarray = field(default_factory=lambda: np.zeros(0))
    accepted: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    labels: dict = field(default_factory=dict)
    states: dict = field(default_factory=dict)
    name: str = ""

    def __post_init__(self):
        self.t = np.asarray(self.t, dtype=float)
        self.kind = np.asarray(self.kind, dtype=str)
        self.innovation = np.asarray(self.innovation, dtype=float)
        self.innovation_var = np.asarray(self.innovation_var, dtype=float)
        if self.innovation.ndim == 1:
            self.innovation = self.innovation[:, None]
        if self.innovation_var.ndim == 1:
            self.innovation_var = self.innovation_var[:, None]
        self.nis = np.asarray(self.nis, dtype=float)
        self.accepted = np.asarray(self.accepted, dtype=bool)
        k = len(self.t)
        for name in ("kind", "innovation", "innovation_var", "nis", "accepted"):
            if len(getattr(self, name)) != k:
                raise ValueError(f"FilterLog.{name} has {len(getattr(self, name))} rows, t has {k}")
        if self.innovation.shape != self.innovation_var.shape:
            raise ValueError(f"FilterLog innovation {self.innovation.shape} and innovation_var "
                             f"{self.innovation_var.shape} differ")

    @classmethod
    def from_update_log(cls, updates, name: str = "", event_names=None, labels=None) -> "FilterLog":
        """Build a :class:`FilterLog` from the navigator's ``UpdateLog`` (duck-typed).

        Reads ``t``, ``kind`` (integer codes mapped through ``event_names``, default the
        filter's ``EVENT_NAMES``; strings are kept), ``innovation``, ``innovation_var``,
        ``nis``, ``accepted`` and, when present, ``estimates``/``std``/``names``: the
        non-navigation states are grouped by name prefix with :data:`STATE_GROUPS`
        (``bg_x`` -> ``gyro_bias`` component ``x`` in rad/s, ``odo_scale`` ->
        ``odometer_scale``, ``mount_pitch`` -> ``mounting`` ...); ``dr``/``dv``/``phi``
        (reset to zero in closed loop) are left out.
        """
        return _from_update_log(cls, updates, name, event_names, labels)

    @property
    def types(self) -> list[str]:
        """Measurement types in order of first appearance."""
        _, idx = np.unique(self.kind, return_index=True)
        return [str(self.kind[i]) for i in sorted(idx)]

    def of_type(self, kind: str) -> dict:
        """Records of one type: ``t``, ``innovation`` and ``innovation_var`` (K_type, dim),
        ``nis``, ``accepted``, ``dim``, ``labels``."""
        m = self.kind == kind
        nu = self.innovation[m]
        dim = int(np.max(np.sum(np.isfinite(nu), axis=1))) if m.any() else 0
        labels = self.labels.get(kind) or [str(i) for i in range(dim)]
        return {"t": self.t[m], "innovation": nu[:, :dim], "innovation_var": self.innovation_var[m][:, :dim],
                "nis": self.nis[m], "accepted": self.accepted[m], "dim": dim, "labels": list(labels)}


#: state-name prefix -> (group name, SI unit) for :meth:`FilterLog.from_update_log`
STATE_GROUPS = {
    "bg": ("gyro_bias", "rad/s"), "ba": ("accel_bias", "m/s^2"),
    "sg": ("gyro_scale", "1"), "sa": ("accel_scale", "1"),
    "time": ("time_offset", "s"), "odo": ("odometer_scale", "1"), "mount": ("mounting", "rad"),
}
_NAV_PREFIXES = ("dr", "dv", "phi")
_DEFAULT_LABELS = {"gnss_pos": ["N", "E", "D"], "gnss_vel": ["vN", "vE", "vD"]}


def _event_names():
    from ..sensors import EVENT_NAMES    # the registry alone: no numba

    return tuple(EVENT_NAMES)


def _from_update_log(cls, updates, name="", event_names=None, labels=None):
    kind = np.asarray(updates.kind)
    if kind.dtype.kind in "iu":
        names = tuple(event_names) if event_names is not None else _event_names()
        kind = np.array([names[int(k)] if 0 <= int(k) < len(names) else f"type{int(k)}" for k in kind], dtype=str)
    states = {}
    est = getattr(updates, "estimates", None)
    sd = getattr(updates, "std", None)
    state_names = list(getattr(updates, "names", []) or [])
    if est is not None and state_names:
        est = np.asarray(est, dtype=float)
        sd = None if sd is None else np.asarray(sd, dtype=float)
        groups = {}
        for j, sname in enumerate(state_names):
            prefix, _, suffix = sname.partition("_")
            if prefix in _NAV_PREFIXES or j >= est.shape[1]:
                continue
            gname, unit = STATE_GROUPS.get(prefix, (sname, ""))
            groups.setdefault(gname, (unit, [], []))[1].append(j)
            groups[gname][2].append(suffix or sname)
        t = np.asarray(updates.t, dtype=float)
        for gname, (unit, cols, labs) in groups.items():
            states[gname] = StateHistory(t, est[:, cols], None if sd is None else sd[:, cols], unit, labs)
    lab = dict(_DEFAULT_LABELS)
    lab.update(labels or {})
    return cls(t=updates.t, kind=kind, innovation=updates.innovation, innovation_var=updates.innovation_var,
               nis=updates.nis, accepted=updates.accepted, labels=lab, states=states, name=name)


class FilterLogBuilder:
    """Collects innovation records one update at a time and builds a :class:`FilterLog`.

    Examples
    --------
    >>> b = FilterLogBuilder()
    >>> b.add_innovation(1.0, "gnss_pos", [0.1, -0.2, 0.3], [1.0, 1.0, 4.0], nis=0.075, accepted=True)
    >>> log = b.build(states={})
    """

    def __init__(self, name: str = ""):
        self.name = name
        self._rows = []

    def add_innovation(self, t, kind, innovation, innovation_var, nis=float("nan"), accepted=True):
        """Record one update (``innovation_var`` is the diagonal of S; a full S may be passed)."""
        nu = np.atleast_1d(np.asarray(innovation, dtype=float))
        s = np.asarray(innovation_var, dtype=float)
        if s.ndim == 2:
            if not np.isfinite(nis):
                nis = float(nu @ np.linalg.solve(s, nu))
            s = np.diag(s)
        self._rows.append((float(t), str(kind), nu, np.atleast_1d(s), float(nis), bool(accepted)))

    def build(self, states=None, labels=None) -> FilterLog:
        """The collected records as a :class:`FilterLog` (NaN-padded to the widest type)."""
        k = len(self._rows)
        m = max((len(r[2]) for r in self._rows), default=1)
        nu = np.full((k, m), np.nan)
        s = np.full((k, m), np.nan)
        for i, r in enumerate(self._rows):
            nu[i, :len(r[2])] = r[2]
            s[i, :len(r[3])] = r[3]
        return FilterLog(t=np.array([r[0] for r in self._rows], dtype=float),
                         kind=np.array([r[1] for r in self._rows], dtype=str) if k else np.zeros(0, dtype=str),
                         innovation=nu, innovation_var=s, nis=np.array([r[4] for r in self._rows], dtype=float),
                         accepted=np.array([r[5] for r in self._rows], dtype=bool), labels=dict(labels or {}),
                         states=dict(states or {}), name=self.name)


def innovation_neg2ll(nis, innovation_var) -> tuple[float, int]:
    """-2 log-likelihood of a filter's innovations, without the constant:
    ``sum_k (NIS_k + ln det S_k)``, ``det S`` from the diagonal of ``S`` (the innovation
    covariance of position/velocity fixes is close to diagonal in NED).

    Rows with a non-finite NIS are left out; NaN-padded components count 1 in ``det S``.
    The innovations of a Kalman filter are independent Gaussians with covariance ``S``
    when its model is right, so this is the likelihood of the measurements given the
    filter's model (prediction-error decomposition): lower is better supported by the
    data, with no reference needed [1]_. Compare runs over the same measurements.

    Returns
    -------
    (value, number of rows used)

    References
    ----------
    .. [1] F. C. Schweppe, "Evaluation of likelihood functions for Gaussian signals",
           IEEE Trans. Information Theory 11(1), 61-70, 1965.
    """
    s = np.asarray(innovation_var, dtype=float)
    v = np.asarray(nis, dtype=float)
    if s.ndim == 1:
        s = s[:, None]
    logdet = np.nansum(np.log(np.where(np.isfinite(s) & (s > 0), s, 1.0)), axis=1)
    ok = np.isfinite(v)
    return float(np.sum(v[ok] + logdet[ok])), int(ok.sum())


def innovation_summary(log: FilterLog, alpha: float = 0.05) -> dict:
    """The filter's self-assessment from its innovations alone (no reference needed):
    ``{"neg2ll", "neg2ll_gnss", "updates", "by_type": nis_summary(log)}`` with the
    -2 log-likelihood of :func:`innovation_neg2ll` over every processed update, accepted
    or not, and over the GNSS updates only (the score ``terranav tune`` minimizes by
    default, :mod:`terranav.estimation.tuning`)."""
    val, n = innovation_neg2ll(log.nis, log.innovation_var)
    by_type = nis_summary(log, alpha)
    gnss = sum(by_type[k]["neg2ll"] for k in ("gnss_pos", "gnss_vel") if k in by_type)
    return {"neg2ll": val, "neg2ll_gnss": float(gnss), "updates": n, "by_type": by_type}


def nis_summary(log: FilterLog, alpha: float = 0.05) -> dict:
    """NIS statistics per measurement type.

    The NIS is the log's value, or recomputed from the innovation and the diagonal of S
    where the log has NaN. Means and the in-bounds fraction use accepted updates only;
    ``neg2ll`` (:func:`innovation_neg2ll`) uses every update of the type.

    Returns
    -------
    dict
        ``{kind: {"updates", "accepted", "rejected", "dof", "nis_mean", "nis_mean_expected",
        "fraction_inside_95", "neg2ll"}}``.
    """
    out = {}
    for kind in log.types:
        r = log.of_type(kind)
        v = r["nis"].copy()
        miss = ~np.isfinite(v)
        if miss.any() and r["dim"]:
            v[miss] = nis(r["innovation"][miss], r["innovation_var"][miss])
        acc = r["accepted"]
        va = v[acc]
        lo, hi = chi2_bounds(max(r["dim"], 1), 1, alpha)
        out[kind] = {"updates": int(len(v)), "accepted": int(acc.sum()), "rejected": int((~acc).sum()),
                     "dof": int(r["dim"]), "nis_mean": float(np.mean(va)) if len(va) else float("nan"),
                     "nis_mean_expected": float(r["dim"]),
                     "fraction_inside_95": float(np.mean((va >= lo) & (va <= hi))) if len(va) else float("nan"),
                     "neg2ll": innovation_neg2ll(v, r["innovation_var"])[0]}
    return out
