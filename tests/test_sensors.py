"""The sensor registry (terranav.sensors): every registered module declares the contract,
its Jacobian touches only the error states it declares to observe and matches central
finite differences of its residual, and the dispatch and the event table take the kinds
from the registry (an unknown kind is refused, never written into another kind's slots)."""

from __future__ import annotations

import numpy as np
import pytest

from terranav.core import ins, rotation
from terranav.core.errors import StateLayout
from terranav.engine.events import build_events
from terranav.core.exceptions import ConfigError
from terranav.core.filter_config import FilterConfig
from terranav.engine.filter_kernel import apply_correction_s
from terranav.engine.kernel_layout import FO_LEVER_GNSS, FO_LEVER_ODO, FOPTS_SIZE
from terranav.sensors import EVENT_DATA_COLS, KINDS, N_KINDS
from terranav.sensors.dispatch import SENSORS, build_measurement_s
from terranav.core.types import ImuData

LAY = StateLayout(scale_factors=True, time_offset=True, odometer_scale=True, mounting=True, gnss_bias=True)
BLOCKS = {"P": (LAY.P_ID, 3), "V": (LAY.V_ID, 3), "PHI": (LAY.PHI_ID, 3), "BG": (LAY.BG_ID, 3),
          "BA": (LAY.BA_ID, 3), "SG": (LAY.SG_ID, 3), "SA": (LAY.SA_ID, 3), "TD": (LAY.TD_ID, 1),
          "OS": (LAY.OS_ID, 1), "MA": (LAY.MA_ID, 2), "GB": (LAY.GB_ID, 3)}


def _state(seed=0):
    rng = np.random.default_rng(seed)
    nav = ins.nav_from([0.8, 0.15, 120.0], [12.0, -7.0, 0.4], np.radians([3.0, -2.0, -30.0]))
    est = np.zeros(LAY.n)
    est[LAY.BG_ID:] = rng.normal(0, 1e-3, LAY.n - LAY.BG_ID)
    est[LAY.TD_ID] = 0.03
    w_b = np.array([0.05, -0.08, 0.3])
    a_n = np.array([0.5, -0.3, 0.1])
    fopts = np.zeros(FOPTS_SIZE)
    fopts[FO_LEVER_GNSS:FO_LEVER_GNSS + 3] = [0.8, -0.4, -1.5]
    fopts[FO_LEVER_ODO:FO_LEVER_ODO + 3] = [-1.2, 0.3, 0.9]
    return nav, est, w_b, a_n, fopts


def _measure(kind, data, nav, est, w_b, a_n, fopts, x=None):
    if x is not None:
        nav = nav.copy()
        apply_correction_s(nav, -x, LAY.to_array())
        est = est.copy()
        est[LAY.BG_ID:] -= x[LAY.BG_ID:]
        w_b = w_b + x[LAY.BG_ID:LAY.BG_ID + 3] + x[LAY.SG_ID:LAY.SG_ID + 3] * w_b
    C = rotation.quat_to_dcm(nav[6:10])
    y = np.full(3, 7.0)          # garbage: the dispatch must clear it
    H = np.full((3, LAY.n), 7.0)
    R = np.full((3, 3), 7.0)
    m = build_measurement_s(kind, data, nav, est, LAY.to_array(), C, w_b, a_n, fopts, y, H, R)
    return m, y[:m].copy(), H[:m].copy(), R[:m, :m].copy()


def test_registry_order_and_contract():
    assert tuple(s.NAME for s in SENSORS) == KINDS
    for code, s in enumerate(SENSORS):
        assert s.KIND == code
        assert 1 <= s.DIM <= 3
        assert 0 < len(s.DATA_COLUMNS) <= EVENT_DATA_COLS
        assert set(s.OBSERVES) <= set(BLOCKS), (s.NAME, s.OBSERVES)
        assert callable(s.events) and callable(s.example_row)
        assert s.example_row().shape == (EVENT_DATA_COLS,)


@pytest.mark.parametrize("sensor", SENSORS, ids=lambda s: s.NAME)
def test_jacobian_only_touches_declared_states_and_matches_finite_differences(sensor):
    nav, est, w_b, a_n, fopts = _state()
    data = sensor.example_row()
    m, y, H, R = _measure(sensor.KIND, data, nav, est, w_b, a_n, fopts)
    assert 1 <= m <= sensor.DIM
    assert np.all(np.isfinite(y)) and np.all(np.diag(R) > 0)
    allowed = np.zeros(LAY.n, bool)
    for b in sensor.OBSERVES:
        off, size = BLOCKS[b]
        allowed[off:off + size] = True
    touched = np.any(H != 0.0, axis=0)
    assert not np.any(touched & ~allowed), [LAY.names()[j] for j in np.flatnonzero(touched & ~allowed)]
    # central differences of the residual w.r.t. every error state, in units where a
    # step is small for that state
    step = np.full(LAY.n, 1e-6)
    step[LAY.P_ID:LAY.P_ID + 3] = 1e-3
    step[LAY.V_ID:LAY.V_ID + 3] = 1e-4
    J = np.zeros_like(H)
    for j in range(LAY.n):
        dx = np.zeros(LAY.n)
        dx[j] = step[j]
        yp = _measure(sensor.KIND, data, nav, est, w_b, a_n, fopts, dx)[1]
        ym = _measure(sensor.KIND, data, nav, est, w_b, a_n, fopts, -dx)[1]
        J[:, j] = (yp - ym) / (2 * step[j])
    scale = np.maximum(np.abs(H), 1.0)
    assert np.all(np.abs(J - H) <= 2e-3 * scale), np.max(np.abs(J - H))


def test_unknown_kind_gives_no_measurement():
    nav, est, w_b, a_n, fopts = _state()
    m, *_ = _measure(N_KINDS, SENSORS[0].example_row(), nav, est, w_b, a_n, fopts)
    assert m == 0


def test_extra_events_of_an_unregistered_kind_are_refused():
    t = np.arange(0.0, 1.0, 0.01)
    imu = ImuData(t, np.zeros((len(t), 3)), np.tile([0.0, 0.0, -9.8], (len(t), 1)), kind="rate")
    cfg = FilterConfig()
    with pytest.raises(ConfigError, match="not a registered sensor"):
        build_events(imu, cfg, extra_events=[(np.array([0.5]), N_KINDS, np.zeros((1, 2)))])
    ev_t, ev_ty, _ = build_events(imu, cfg, extra_events=[(np.array([0.5]), KINDS.index("zupt"),
                                                             np.full((1, 1), 0.01))])
    assert list(ev_ty) == [KINDS.index("zupt")] and list(ev_t) == [0.5]
