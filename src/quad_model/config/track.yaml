# The experiments' track (SPEC section 5): flown by the DFBC (its minimum-snap plan) and by the
# G&CNet's waypoint flights (targets: track), so both fly the same corners. Read by quad_model.track.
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
