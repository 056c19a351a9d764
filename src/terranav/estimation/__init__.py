"""Estimation tools around the filter: alignment, time calibration, tuning, error budget,
sensor calibration, Allan variance, odometer models, starts without GNSS."""
