# Defaults merged under every scenario that says `base: defaults`: the "default noise" of the
# flight stack's sensors (Bebop-class MEMS IMU at 500 Hz, OptiTrack at 120 Hz).
control_rate: 500.0
physics_rate: 1000.0
lockstep: true
seed: 1
sensors:
  accel_noise: 0.05          # m/s^2 per sample
  gyro_noise: 0.003          # rad/s per sample
  rotor_noise: 10.0          # rpm per sample
  accel_bias: [0.05, -0.03, 0.02]
  gyro_bias: [0.002, -0.001, 0.0015]
mocap:
  inline: true
  rate: 120.0
  latency: 0.01
  position_noise: 0.0005     # m
  attitude_noise_deg: 0.1
crash: {ground_z: 0.0, arena_half_size: 5.0}
record: {storage: mcap, segment_seconds: 1.0}
