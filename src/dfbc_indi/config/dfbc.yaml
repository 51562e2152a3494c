# DFBC baseline (SPEC section 5): minimum-snap planner, INDI tracker, alpha sweep.
# track: the experiments' track is quad_model's config/track.yaml (one definition, shared with the
# G&CNet's track flights); a dfbc.yaml given as config_file may hold a track: section of its own
planner:
  mu_r: 1.0
  mu_psi: 1.0
  degree: 7               # exact optimum of the snap integral (x^(8) = 0 on each segment)
  yaw_degree: 3
  start_zero_derivatives: 3   # v, a, jerk zero at the start: from rest with zero body rates
  allocation: optimized   # all segment times optimized for least snap under the fixed total time
tracker:
  # desired accelerations per error: with INDI's inversion of the vehicle's own model (its vehicle
  # file) the same gains serve every vehicle of this model (the Crazyflie: track_dfbc_crazyflie)
  kp_pos: [10.0, 10.0, 10.0]     # 1/s^2
  kd_vel: [6.0, 6.0, 6.0]        # 1/s
  k_att: [12.0, 12.0, 6.0]       # 1/s
  k_rate: [30.0, 30.0, 15.0]     # 1/s
  filter_cutoff_hz: 30.0
  filter_order: 2
  control_period: 0.002          # s, nominal; the graph's tick
  max_tilt_deg: 75.0             # below the 80 deg crash rule; 60 deg capped the sweep at alpha 1.55
  rotor_lead: 3.0
  yaw_effectiveness: combined
sweep:
  alpha_start: 0.7
  alpha_step: 0.05
  alpha_max: 2.0
  laps_flown: 4
  # side weight: a 40 g mass on the left bumper (~15 cm out): -0.06 N m roll (paper, Fig. 10)
  weight_mass: 0.04
  weight_moment: [-0.06, 0.0, 0.0]
  sim_dt: 0.001
  control_period: 0.002
  lost_track_error: 0.5    # m; farther from the reference = did not finish (lost the track)
