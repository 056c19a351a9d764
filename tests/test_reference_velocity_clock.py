"""A reference whose velocity runs on the IMU's clock (``[inputs.reference] velocity_clock =
"imu"``, KITTI's OXTS) is scored with its velocity re-timed by the IMU's time offset
(:func:`terranav.core.ins.velocity_on_position_clock`, issue #15)."""

from __future__ import annotations

import numpy as np
import pytest

from terranav.core.exceptions import InputError
from terranav.core.ins import nav_from_reference, velocity_on_position_clock, VN
from terranav.core.types import Trajectory


def _late_velocity_reference(tau, rate_hz=100.0, span_s=20.0):
    """A turning reference whose velocity field is that of ``tau`` seconds earlier (the OXTS
    case): true velocity ``v(t) = [A sin(w t), A cos(w t), 0.1 t]``, recorded ``v(t - tau)``."""
    t = 1000.0 + np.arange(0.0, span_s, 1.0 / rate_hz)
    A, w = 10.0, 0.4

    def v_true(tt):
        return np.column_stack([A * np.sin(w * tt), A * np.cos(w * tt), 0.1 * tt])

    lla = np.column_stack([np.full_like(t, 0.85), np.full_like(t, 0.15), 100.0 + 0.01 * (t - t[0])])
    rpy = np.column_stack([np.zeros_like(t), np.zeros_like(t), wrap(w * t)])
    ref = Trajectory(t, lla, v_true(t - tau), rpy, source="late-velocity reference")
    return ref, v_true


def wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def test_velocity_is_moved_onto_the_position_clock():
    tau = 0.052
    ref, v_true = _late_velocity_reference(tau)
    out = velocity_on_position_clock(ref, tau)
    inside = ref.t <= ref.t[-1] - tau            # beyond the last record it is held
    err = out.v_n[inside] - v_true(ref.t[inside])
    # linear interpolation of a 10 m/s, 0.4 rad/s circle at 100 Hz: |v''| dt^2 / 8 = 2e-5 m/s
    assert np.max(np.abs(err)) < 3e-5
    # the recorded field was off by |a| tau = 10 * 0.4 * 0.052 = 0.21 m/s
    raw = ref.v_n[inside] - v_true(ref.t[inside])
    assert np.max(np.hypot(raw[:, 0], raw[:, 1])) == pytest.approx(10.0 * 0.4 * tau, rel=1e-3)
    np.testing.assert_array_equal(out.t, ref.t)
    np.testing.assert_array_equal(out.lla, ref.lla)
    np.testing.assert_array_equal(out.rpy, ref.rpy)
    np.testing.assert_array_equal(out.v_n[~inside], np.repeat(ref.v_n[-1:], (~inside).sum(), axis=0))


def test_same_retiming_as_the_initial_velocity():
    tau = 0.045
    ref, _ = _late_velocity_reference(tau)
    t0 = float(ref.t[137])
    out = velocity_on_position_clock(ref, tau)
    # the scored velocity at t0 is the initial velocity nav_from_reference takes for that offset
    v0 = nav_from_reference(ref, t0, tau)[VN:VN + 3]
    np.testing.assert_allclose(out.v_n[137], v0, atol=1e-12)


def test_zero_offset_is_the_reference_and_bad_offsets_are_refused():
    ref, _ = _late_velocity_reference(0.05)
    assert velocity_on_position_clock(ref, 0.0) is ref
    for bad in (np.nan, 1.5, -2.0):
        with pytest.raises(InputError, match="velocity offset"):
            velocity_on_position_clock(ref, bad)
