"""Landing approaches as time series: trajectories, the simulated IMU and the thesis's UKF.

One stage a module: ``trajectory`` (vehicle and deck motion over time, 48 Hz frame times),
``imu`` (accelerometer and gyro at 200 Hz from a trajectory), ``ukf`` (the deck-state
estimator of the thesis's chapter 4), ``frames`` (a trajectory's frames as scene specs),
``run`` (render, detect, estimate, in resumable parts), ``metrics`` (per-sequence figures)
and ``video`` (overlays and the MP4).
"""
