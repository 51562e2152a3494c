# Pre-registered verdict rules: how each claim of the paper is judged (reports/README.md, made by
# flight-experiment report all) and how the robustness maps and the sag curve judge a point
# (reports/robustness_maps.md, made by flight-robustness report). Schema: flight_campaigns.verdicts.
#
# These rules are fixed before the flights they judge. A rule changes only in a commit of its own
# whose message says why, never in the same commit as the figures it judges (docs/verdicts.md).
claims:
  hover_no_overshoot:          # claim 1: nominal G&CNet on the ideal plant
    max_overshoot_m: 0.1       # every leg arrives and no leg overshoots its waypoint by this much
  gap_dives_or_overshoots:     # claim 2: the same under the reality gap
    margin_m: 0.05             # forward leg's dive or overshoot exceeds the ideal plant's by this much
  adaptive_reduces:            # claim 3: adaptive vs nominal under the gap, forward leg
    energy: commands           # hover legs' E(T) integrates the applied commands (no battery sag there)
  track_energy:                # claim 4: adaptive G&CNet vs every DFBC alpha that finishes 4 laps
    energy: commands           # the paper's E = integral ||u||^2 of the commands (rotors reach them: no sag)
  weight_fails_early:          # claims 5 (ideal plant) and 5b (under the found gap), with the side weight
    # paper: the DFBC crashed at 1.05, so its last finisher was 1.00; one sweep step either way
    last_finishing_alpha: {min: 0.95, max: 1.05}
    # under battery sag the commands above the reachable limit are never flown: energy from what turned
    energy: rotor_speeds
    gcnet_less_energy_than_every_finishing_dfbc: true   # paper: "outperforms all of the DFBC methods"
    gcnet_faster_than_every_finishing_dfbc: true        # paper: "flying faster than all of the DFBC flights"
    saturation_limit: plant    # at the rotors' reachable limit (u_max of the plant's start event), not the model's 1
    min_failing_saturation: 0.2   # the first failing DFBC has one rotor at that limit in >= 20 % of its commands
  altitude:                    # claim 6
    min_gate_passes: 8
# how a robustness map's point is judged (flight-robustness sweep / report)
maps:
  criterion: 0.9               # a point is tolerated when the success rate's interval lies above this
  confidence: 0.95             # Wilson score interval
  draws: 200                   # independent draws per point and seed set
  seed_sets: 3                 # the campaign repeated on this many seed sets; the spread is shown
  # failure classes of a failed flight, checked in this order: crash, saturation, offset, no_reach
  saturation_fraction: 0.2     # a rotor command at the plant's reachable limit in >= this share of ticks
  offset_max_m: 0.5            # hover: ends still, within this of the target but outside 0.1 m: steady offset
  settled_speed_m_s: 0.1       # hover: "still" at the end
  # track maps' starts, uniform in this box around hover at the first corner (offsets: m, m/s, rad,
  # rad/s; rotors: rpm around the trim speed)
  track_start_box:
    position_m: [0.2, 0.2, 0.1]
    velocity_m_s: [0.1, 0.1, 0.1]
    attitude_rad: [0.05, 0.05, 0.1]
    rates_rad_s: [0.1, 0.1, 0.1]
    rotor_rpm: 200.0
# claim 5 said as it is: the DFBC's first failing alpha against battery sag, with the side weight
sag_curve:
  sag_percent: {start: 0, step: 1, max: 40}
  alphas: {start: 0.7, step: 0.05, max: 1.75}
  starts: 10                   # track starts per (sag, alpha), drawn from maps.track_start_box
  criterion: 0.9               # an alpha finishes when at least this share of its starts finish
  paper_first_failing_alpha: 1.05
# graph spot checks of the maps (flight-robustness spot)
spots:
  starts: 20                   # of the map point's own draws, flown through the graph
