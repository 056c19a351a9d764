"""Storage layout of the compiled loop, derived from one table.

Every loop-carried quantity of :func:`terranav.engine.filter_kernel.run_filter` lives in three
flat arrays (``sv`` floats, ``sm`` matrices, ``si`` integers), and every option and log
row is a flat array too. Their offsets are *allocated* here, block after block, by
:class:`Blocks`: no offset is numbered by hand, a block's size is stated once, and the
blocks kept per aiding-sensor kind (NIS averages, acceptance and rejection counters,
NIS-high hysteresis) are sized by the sensor registry (:mod:`terranav.sensors.registry`),
so adding a sensor grows them instead of overwriting the block that follows.

:func:`tables` returns every block of every array as ``(array, name, offset, size)``;
``tests/test_kernel_layout.py`` checks that no two blocks of one array overlap and that
each array's size covers its blocks, and :func:`terranav.engine.checkpoint.layout_fingerprint`
hashes the table into every checkpoint (a checkpoint from another layout is refused).

The error-state layout itself (which states exist, their offsets) is
:class:`terranav.core.errors.StateLayout`; the navigation vector (lat, lon, h, v_n, q_bn)
is :mod:`terranav.core.ins` (``LAT .. QZ``).
"""

from __future__ import annotations

from ..core.ins import NAV_SIZE
from ..sensors.registry import N_KINDS


class Blocks:
    """Allocator of named, contiguous blocks in one flat array.

    ``add(name, size)`` returns the offset of a new block right after the previous one;
    ``size`` is the array length so far. Blocks whose size depends on the number of
    error states ``n`` are described by :meth:`add_per_state` (``per_state`` values per
    state, placed after every fixed block).
    """

    def __init__(self, array: str):
        self.array = array
        self.blocks: list[tuple[str, int, int]] = []
        self.size = 0
        self.per_state: list[tuple[str, int]] = []

    def add(self, name: str, size: int = 1) -> int:
        if self.per_state:
            raise RuntimeError(f"{self.array}: fixed block {name!r} after a per-state block")
        if size < 1:
            raise ValueError(f"{self.array}.{name}: size {size} < 1")
        off = self.size
        self.blocks.append((name, off, size))
        self.size += size
        return off

    def add_per_state(self, name: str, per_state: int) -> int:
        """A block of ``per_state * n`` values after the fixed blocks; returns the index
        (0, 1, ...) of the block among the per-state blocks."""
        self.per_state.append((name, per_state))
        return len(self.per_state) - 1

    def length(self, n: int) -> int:
        """Array length for an ``n``-state error layout."""
        return self.size + n * sum(p for _, p in self.per_state)

    def table(self, n: int) -> list[tuple[str, str, int, int]]:
        """``(array, name, offset, size)`` of every block for ``n`` states."""
        rows = [(self.array, name, off, size) for name, off, size in self.blocks]
        off = self.size
        for name, p in self.per_state:
            rows.append((self.array, name, off, p * n))
            off += p * n
        return rows


# ---- float state vector ``sv`` -----------------------------------------------------------------
_SV = Blocks("sv")
SV_NAV = _SV.add("nav", NAV_SIZE)        #: navigation state (lat, lon, h, v_n, q_bn)
SV_MEM = _SV.add("mem", 6)               #: mechanization memory (position and velocity rates)
SV_GP = _SV.add("g_prev", 3)             #: previous compensated angle increment (coning)
SV_AP = _SV.add("a_prev", 3)             #: previous compensated velocity increment (sculling)
SV_WB = _SV.add("w_b", 3)                #: latest angular rate w_ib^b [rad/s]
SV_FB = _SV.add("f_b", 3)                #: latest specific force f^b [m/s^2]
SV_AN = _SV.add("a_n", 3)                #: latest acceleration in n [m/s^2]
SV_TNOW = _SV.add("t_now")               #: time the state refers to [s]
SV_PENDT = _SV.add("pending_t")          #: pending covariance-propagation time (cov_every > 1) [s]
SV_PENDTQ = _SV.add("pending_tq")        #: pending process-noise time, scaled by the saturation factor [s]
SV_NIS = _SV.add("nis_ema", N_KINDS)     #: moving average of NIS/m per sensor kind
SV_NAVGOOD = _SV.add("nav_good", NAV_SIZE)   #: last navigation state that passed the health check
# GNSS position supervision (filter_kernel._gnss_supervise), offsets inside the block:
G_T_ANCHOR = 0    #: time of the last GNSS position accepted inside the gate [s]
G_T_PREV = 1      #: time of the previous GNSS position (accepted or not) [s]
G_R_PREV = 2      #: 3: its residual INS minus GNSS after its update, NED [m]
G_T_UNTIL = 5     #: the solution is untrusted before this time (end of a long IMU gap + its length) [s]
SV_GNSS_SIZE = 6
SV_GNSS = _SV.add("gnss_supervision", SV_GNSS_SIZE)
#: then, per error state: total estimates ``est`` (n), error state ``x`` (n), last good ``est`` (n)
SV_EST = _SV.size
SV_FIXED = _SV.size
_SV.add_per_state("est", 1)
_SV.add_per_state("x", 1)
_SV.add_per_state("est_good", 1)

# ---- matrices ``sm`` (SM_SIZE, n, n) ------------------------------------------------------------
_SM = Blocks("sm")
SM_P = _SM.add("P")                      #: error-state covariance
SM_PHI = _SM.add("Phi")                  #: smoother transition since the last update
SM_FSUM = _SM.add("F_sum")               #: pending sum of F dt (cov_every > 1)
SM_PGOOD = _SM.add("P_good")             #: last covariance that passed the health check
SM_SIZE = _SM.size

# ---- integers ``si`` ----------------------------------------------------------------------------
_SI = Blocks("si")
SI_STARTED = _SI.add("started")
SI_PENDCNT = _SI.add("pending_count")
SI_FIRST = _SI.add("accepted", N_KINDS)          #: accepted updates per kind (forced-first logic)
SI_REJRUN = _SI.add("rejected_run", N_KINDS)     #: consecutive rejections per kind
SI_NISHIGH = _SI.add("nis_high", N_KINDS)        #: NIS moving average above bound, per kind (hysteresis)
SI_NEED_REINIT = _SI.add("need_reinit")
SI_K = _SI.add("k")                              #: global index of the next IMU sample
SI_N_REINIT = _SI.add("n_reinit")
SI_N_GAP = _SI.add("n_gap")
SI_N_REPAIR = _SI.add("n_repair")
SI_N_RESTORE = _SI.add("n_restore")
SI_N_UPD_NONFINITE = _SI.add("n_update_nonfinite")
SI_N_EV_INVALID = _SI.add("n_event_invalid")
SI_N_SAT = _SI.add("n_saturated")
SI_HL_DROPPED = _SI.add("health_rows_dropped")
SI_SINCE_CHECK = _SI.add("since_check")
SI_DEGRADED = _SI.add("degraded")
SI_N_NIS_HIGH = _SI.add("n_nis_high")
SI_N_STUCK = _SI.add("n_stuck")
#: bits: 1 a previous GNSS position, 2 an anchor exists, 4 the last accepted one was forced
#: outside the gate
SI_GNSS_HAVE = _SI.add("gnss_have")
SI_GNSS_JUMP = _SI.add("gnss_jump")      #: the current run of rejected GNSS positions is a jump
SI_CONFIRM = _SI.add("confirm")          #: accepted GNSS positions still needed after a re-initialization
SI_N_INFLATE = _SI.add("n_inflate")      #: position covariance inflations (soft recovery)
SI_N_REFUSED = _SI.add("n_refused")      #: runs of rejected GNSS positions not justifying a re-initialization
SI_N_JUMP = _SI.add("n_jump")            #: GNSS position jumps detected
SI_HL_COUNT = _SI.add("health_rows")     #: health rows written by the current call
SI_SIZE = _SI.size

# ---- integer options ``iopts`` ------------------------------------------------------------------
_IO = Blocks("iopts")
IO_CLOSED_LOOP = _IO.add("closed_loop")
IO_COV_EVERY = _IO.add("cov_every")
IO_SMOOTH = _IO.add("smooth")
IO_FORCE_FIRST = _IO.add("force_first")
IO_YAW_RESET = _IO.add("yaw_nullspace_reset")
IO_SCALE_CONSIDER = _IO.add("odometer_scale_consider")
IOPTS_SIZE = _IO.size

# ---- float options ``fopts`` --------------------------------------------------------------------
_FO = Blocks("fopts")
FO_LEVER_GNSS = _FO.add("lever_arm_gnss_b", 3)   #: IMU -> GNSS antenna, body frame [m]
FO_LEVER_ODO = _FO.add("lever_arm_odo_b", 3)     #: IMU -> odometer wheel, body frame [m]
FO_THR = _FO.add("chi2_threshold", 4)            #: gate thresholds for m = 0..3
FOPTS_SIZE = _FO.size

# ---- update-log rows ``upd`` --------------------------------------------------------------------
_U = Blocks("upd")
U_T = _U.add("t")
U_TYPE = _U.add("kind")
U_NIS = _U.add("nis")
U_OK = _U.add("accepted")
U_K = _U.add("k")
U_Y = _U.add("innovation", 3)            #: NaN-padded beyond the measurement dimension
U_S = _U.add("innovation_var", 3)
U_EST = _U.size                          #: then n estimates, n sigmas
_U.add_per_state("estimate", 1)
_U.add_per_state("std", 1)

# ---- health-log rows ``hl`` ---------------------------------------------------------------------
_HL = Blocks("hl")
_HL.add("t")
_HL.add("code")
_HL.add("value")
_HL.add("k")
_HL.add("kind")                          #: sensor kind of the event (-1: none)
HL_COLS = _HL.size

#: every allocator, for :func:`tables`
ARRAYS = (_SV, _SM, _SI, _IO, _FO, _U, _HL)


def sv_size(n: int) -> int:
    """Length of the float state vector for an n-state layout."""
    return _SV.length(n)


def upd_cols(n: int) -> int:
    """Columns of an update-log row for an n-state layout."""
    return _U.length(n)


def tables(n: int = 0) -> list[tuple[str, str, int, int]]:
    """``(array, block, offset, size)`` of every block of every array, for ``n`` states."""
    out = []
    for b in ARRAYS:
        out.extend(b.table(n))
    return out
