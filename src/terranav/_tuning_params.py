"""The configuration keys ``terranav tune`` can tune (:data:`CONFIG_PARAMS`), in a module
of their own: the CLI lists them in its help without importing :mod:`terranav.tuning`
(numpy, numba). :mod:`terranav.tuning` re-exports them."""

#: configuration key (datasheet units) -> the FilterConfig fields it sets (one factor)
CONFIG_PARAMS = {
    "imu.arw_deg_sqrth": ("noise.gyro_arw",),
    "imu.vrw_mps_sqrth": ("noise.accel_vrw",),
    "imu.gyro_bias_dph": ("noise.gyro_bias_sigma",),
    "imu.accel_bias_mg": ("noise.accel_bias_sigma",),
    "imu.corr_time_h": ("noise.gyro_bias_tau", "noise.accel_bias_tau"),
    "gnss.vel_sigma_mps": ("gnss_vel_sigma",),
    "odometer.sigma_mps": ("odometer_sigma",),
    "odometer.nhc_sigma_lateral_mps": ("nhc_sigma_lateral",),
    "odometer.nhc_sigma_vertical_mps": ("nhc_sigma_vertical",),
    "filter.init_pos_std_m": ("init_pos_std",),
    "filter.init_vel_std_mps": ("init_vel_std",),
    "filter.init_att_std_deg": ("init_att_std",),
}
