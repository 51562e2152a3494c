# The paper's experiments (SPEC section 6) as flights of the ROS 2 graph. Each flight is a
# scenario of config/scenarios plus overrides (deep-merged). A sweep repeats a flight over a
# controller parameter until the first crash (or its max). The reality gap and the side weight
# are defined once here, as YAML anchors.
reality_gap: &reality_gap
  disturbances: {forward_pitch: {gain: 0.003, cutoff_hz: 2.0}}   # + the default sensor noise and 10 ms mocap latency
ideal_plant: &ideal_plant
  sensors: {accel_noise: 0.0, gyro_noise: 0.0, rotor_noise: 0.0, accel_bias: [0, 0, 0], gyro_bias: [0, 0, 0]}
  mocap: {inline: true, rate: 120.0, latency: 0.0, position_noise: 0.0, attitude_noise_deg: 0.0}
side_weight: &side_weight
  disturbances: {side_weight: &weight {moment: [-0.06, 0.0, 0.0], mass: 0.04}}
# the gap that makes the DFBC fail with the weight near the paper's alpha 1.05 (flight-robustness
# sweep --controllers dfbc_weight: reports/robustness_maps.md): rotors 20 % short of w_max
weight_and_weak_rotors: &weight_and_weak_rotors
  disturbances: {side_weight: *weight, battery_sag: 0.2}

experiments:
  headline:
    description: the main job - adaptive waypoint G&CNet vs DFBC at alpha = 1.0 on the track with the side weight, 4 laps each
    flights:
      gcnet:            {scenario: track_gcnet, set: {<<: *side_weight, duration: 24.0}}
      dfbc_alpha_1.00:  {scenario: track_dfbc, set: {<<: *side_weight, controller: {params: {alpha: 1.0}}}}
  hover_square:
    description: hover-to-hover 3 x 4 m rectangle, 10 laps, target switched every 4 s; nominal vs adaptive, ideal vs reality gap
    flights:
      nominal_ideal:    {scenario: hover_square, set: {<<: *ideal_plant, duration: 160.0}}
      nominal_gap:      {scenario: hover_square, set: {<<: *reality_gap, duration: 160.0}}
      adaptive_ideal:   {scenario: hover_square, set: {<<: *ideal_plant, duration: 160.0, controller: {model: hover_adaptive}}}
      adaptive_gap:     {scenario: hover_square, set: {<<: *reality_gap, duration: 160.0, controller: {model: hover_adaptive}}}
  waypoint_track:
    description: consecutive waypoints, 4 laps of the track; adaptive waypoint G&CNet vs DFBC over the alpha sweep
    flights:
      gcnet:            {scenario: track_gcnet}
      dfbc:             {scenario: track_dfbc, sweep: {param: alpha, start: 0.7, step: 0.05, max: 2.5}}
  robustness:
    description: the track with a weight on the left side (about -0.06 N m roll); DFBC sweep until it crashes, G&CNet
    flights:
      gcnet:            {scenario: track_gcnet, set: {<<: *side_weight, duration: 24.0}}   # slower with the weight: 4 laps take ~21 s
      dfbc:             {scenario: track_dfbc, set: *side_weight, sweep: {param: alpha, start: 0.7, step: 0.05, max: 2.5}}
  altitude:
    description: the track with the third waypoint 1 m higher, flown by the waypoint network
    flights:
      gcnet:            {scenario: track_gcnet, set: {track_offset: [[0, 0, 0], [0, 0, 0], [0, 0, -1.0], [0, 0, 0]]}}
  robustness_gap:
    description: the track with the side weight and rotors that reach 20 % less than the model's w_max, the gap found by the robustness sweep; DFBC sweep until it crashes, G&CNet
    gap: the side weight and rotors 20 % short of w_max (battery sag)
    flights:
      gcnet:            {scenario: track_gcnet, set: {<<: *weight_and_weak_rotors, duration: 24.0}}
      dfbc:             {scenario: track_dfbc, set: *weight_and_weak_rotors, sweep: {param: alpha, start: 0.9, step: 0.05, max: 2.5}}
