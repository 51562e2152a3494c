# Estimator parameters: the one source of their defaults. This file is a ROS 2 params file
# (usable as --params-file; sections are the node names the launcher gives: ekf, moment_estimator);
# the nodes declare every entry below with these values as defaults,
# and the pure cores load the same mapping (state_estimator.config).
ekf:
  ros__parameters:
    # IMU noise as continuous densities; a discrete std sigma at rate f is sigma / sqrt(f)
    # defaults match flight_bringup's default sensors (0.05 m/s^2 and 0.003 rad/s per sample at 500 Hz)
    accel_noise_density: 0.0025    # m/s^2/sqrt(Hz)   (0.056 m/s^2 std per sample at 500 Hz)
    gyro_noise_density: 0.00015    # rad/s/sqrt(Hz)   (0.0034 rad/s std per sample at 500 Hz)
    accel_bias_random_walk: 0.001  # m/s^3/sqrt(Hz)
    gyro_bias_random_walk: 0.0001  # rad/s^2/sqrt(Hz)
    mocap_position_std: 0.001      # m, per axis
    mocap_attitude_std: 0.0035     # rad, per axis (0.2 deg)
    # a pose captured at s is applied at the first imu with stamp >= s + delay; must exceed
    # the mocap latency, else poses arrive after their tick and are dropped (counted)
    mocap_apply_delay: 0.02        # s
    history_duration: 0.25         # s of imu inputs and states kept for re-propagation
    compensate_latency: true       # false: a pose is taken as a measurement of the apply tick
    init_velocity_std: 0.5         # m/s
    init_accel_bias_std: 0.3       # m/s^2
    init_gyro_bias_std: 0.05       # rad/s
    max_imu_gap: 0.1               # s, a larger stamp gap between imu samples is rejected as a time jump
moment_estimator:
  ros__parameters:
    cutoff_hz: 8.0                 # SPEC section 4: 2nd-order causal Butterworth at 8 Hz
    filter_order: 2
    rate_hz: 500.0                 # the filter is designed for this sample rate; stamps are checked against it
    rate_tolerance: 0.2            # relative deviation of a stamp step from 1/rate that is counted as irregular
    reset_gap: 0.1                 # s, a stamp gap larger than this restarts the filter
