"""Navigator.run: aiding stamped outside the IMU record is not used and is counted."""

from __future__ import annotations

import numpy as np

from test_timecal import sim_drive  # noqa: F401  (fixture: 4-minute simulated drive)
from terranav.core.types import ImuData


def test_aiding_outside_the_imu_record_is_dropped_and_counted(sim_drive):
    from terranav.engine.navigator import Navigator
    from terranav.core.types import GnssData

    imu, gnss, nav0, cfg = sim_drive
    k0 = int(np.searchsorted(imu.t, 20.0))
    sub = ImuData(imu.t[k0:], imu.gyro[k0:], imu.accel[k0:], kind=imu.kind)
    sol = Navigator(cfg).run(sub, nav0, gnss=gnss)
    n_before = int((gnss.t < sub.t[0]).sum())
    assert n_before >= 19
    assert sol.info["events_outside_imu_span"] == {"gnss_pos": {"before": n_before, "after": 0}}
    assert sol.updates.t.min() >= sub.t[0]
    inside = GnssData(gnss.t[gnss.t >= sub.t[0]], gnss.lla[gnss.t >= sub.t[0]],
                      std_ned=gnss.std_ned[gnss.t >= sub.t[0]], simulated=True)
    ref = Navigator(cfg).run(sub, nav0, gnss=inside)
    np.testing.assert_array_equal(sol.nav, ref.nav)
