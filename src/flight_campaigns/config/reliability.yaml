# The fault matrix and the soak of `flight-reliability` (reports/reliability.md). Each case is a
# scenario of config/scenarios plus overrides (deep-merged), its `faults` and `on_death` as in
# any scenario (flight_ros.faults). `expect`: recover (flies to its end without a crash, each
# fault's failsafe cleared), end (the run ends with an error naming the dead node, bag kept),
# continue (the flight goes on without the dead node, in the failsafe or degraded: to its end
# or to a crash), unchanged (lockstep streams identical to the case named by `compare`); what each
# must show is flight_campaigns.reliability.verdict. A case flies in the scenario's arrangement (all:
# one container) unless its `set` names another (`compose: separate`: a process per node).
hover: &hover {duration: 3.0}
cases:
  baseline:             {scenario: hover_point, expect: recover, set: *hover}
  drop_state:           {scenario: hover_point, expect: recover, set: {<<: *hover, faults: [{kind: drop, topic: state/odom, at: 1.0, duration: 0.1}]}}
  drop_imu:             {scenario: hover_point, expect: recover, set: {<<: *hover, faults: [{kind: drop, topic: imu, at: 1.0, duration: 0.05}]}}
  drop_pose:            {scenario: hover_point, expect: recover, set: {<<: *hover, faults: [{kind: drop, topic: optitrack/pose, at: 1.0, duration: 0.5}]}}
  corrupt_state_nan:    {scenario: hover_point, expect: recover, set: {<<: *hover, faults: [{kind: corrupt, topic: state/odom, at: 1.0, duration: 0.02, how: nan}]}}
  corrupt_imu_nan:      {scenario: hover_point, expect: recover, set: {<<: *hover, faults: [{kind: corrupt, topic: imu, at: 1.0, duration: 0.01, how: nan}]}}
  corrupt_rotors_short: {scenario: hover_point, expect: recover, set: {<<: *hover, faults: [{kind: corrupt, topic: rotor_speeds, at: 1.0, duration: 0.01, how: short}]}}
  corrupt_cmd_nan:      {scenario: hover_point, expect: recover, set: {<<: *hover, faults: [{kind: corrupt, topic: rotor_cmd, at: 1.0, duration: 0.01, how: nan}]}}
  corrupt_state_past:   {scenario: hover_point, expect: recover, set: {<<: *hover, faults: [{kind: corrupt, topic: state/odom, at: 1.0, duration: 0.01, how: past}]}}
  corrupt_state_future: {scenario: hover_point, expect: recover, set: {<<: *hover, faults: [{kind: corrupt, topic: state/odom, at: 1.0, duration: 0.01, how: future}]}}
  rogue_commander:      {scenario: hover_point, expect: unchanged, compare: baseline, set: {<<: *hover, faults: [{kind: rogue, at: 0.5, duration: 1.0}]}}
  rogue_commander_separate: {scenario: hover_point, expect: unchanged, compare: baseline, set: {<<: *hover, compose: separate, faults: [{kind: rogue, at: 0.5, duration: 1.0}]}}
  rogue_signed_separate: {scenario: hover_point, expect: unchanged, compare: baseline, set: {<<: *hover, compose: separate, faults: [{kind: rogue, at: 0.5, duration: 1.0, signed: true}]}}
  starve_ekf:           {scenario: hover_point, expect: unchanged, compare: baseline, set: {<<: *hover, faults: [{kind: starve, node: ekf, at: 0.5, duration: 2.0, share: 0.2}]}}
  freeze_ekf:           {scenario: hover_point, expect: recover, set: {<<: *hover, faults: [{kind: freeze, node: ekf, at: 1.0, duration: 0.2}]}}
  freeze_controller:    {scenario: hover_point, expect: recover, set: {<<: *hover, faults: [{kind: freeze, node: gcnet_controller, at: 1.0, duration: 0.2}]}}
  kill_ekf_respawn:     {scenario: hover_point, expect: recover, set: {<<: *hover, faults: [{kind: kill, node: ekf, at: 1.0}], on_death: {ekf: respawn}}}
  kill_controller_respawn: {scenario: hover_point, expect: recover, set: {<<: *hover, faults: [{kind: kill, node: gcnet_controller, at: 1.0, signal: SIGTERM}], on_death: {gcnet_controller: respawn}}}
  kill_moment_respawn:  {scenario: hover_square_adaptive_roll, expect: recover, set: {duration: 3.0, faults: [{kind: kill, node: moment_estimator, at: 1.0}], on_death: {moment_estimator: respawn}}}
  kill_moment_continue: {scenario: hover_square_adaptive_roll, expect: continue, set: {duration: 3.0, faults: [{kind: kill, node: moment_estimator, at: 1.0}], on_death: {moment_estimator: continue}}}
  kill_ekf_end:         {scenario: hover_point, expect: end, set: {<<: *hover, faults: [{kind: kill, node: ekf, at: 1.0, signal: SIGTERM}]}}
  dfbc_freeze_ekf:      {scenario: track_dfbc, expect: recover, set: {duration: 3.0, faults: [{kind: freeze, node: ekf, at: 1.5, duration: 0.1}]}}
# 10 minutes of sim time in lockstep, every node of the adaptive graph in its own process so that
# each node's memory is its process's (sampled every `sample_s` wall seconds)
soak: {scenario: hover_square_adaptive_roll, duration: 600.0, compose: separate, sample_s: 2.0}
