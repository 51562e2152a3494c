# DFBC baseline (SPEC section 5): track, minimum-snap planner, INDI tracker, alpha sweep.
# The G&CNet consecutive-waypoint flights use the same track corners.
track:
  # NED [m], flight order: 4 m along +x, 3 m along +y, back along -x, back along -y
  # (clockwise seen from above), centred in the 10 x 10 m arena, 1.5 m above the floor.
  corners:
    - [-2.0, -1.5, -1.5]
    - [ 2.0, -1.5, -1.5]
    - [ 2.0,  1.5, -1.5]
    - [-2.0,  1.5, -1.5]
  laps: 10
  total_time: 40.0        # s, at alpha = 1
  start_yaw_deg: 0.0      # hover start on corners[0]
  first_yaw_deg: 45.0     # yaw at corners[1]; +yaw_step at each next waypoint (unwrapped)
  yaw_step_deg: 90.0
planner:
  mu_r: 1.0
  mu_psi: 1.0
  degree: 7               # exact optimum of the snap integral (x^(8) = 0 on each segment)
  yaw_degree: 3
  start_zero_derivatives: 3   # v, a, jerk zero at the start: from rest with zero body rates
  allocation: optimized   # all segment times optimized for least snap under the fixed total time
