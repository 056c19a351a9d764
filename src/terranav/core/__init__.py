"""Frames, Earth model, rotations, strapdown mechanization, the error-state model, Kalman
primitives, IMU error models, units and the filter's options object."""
