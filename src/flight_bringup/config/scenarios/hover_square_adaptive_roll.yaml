base: defaults
description: adaptive hover G&CNet, hover-to-hover rectangle under a constant 0.03 N m roll moment, 2 laps
duration: 32.0
rotor_limits: hover
disturbances: {constant_moment: [0.03, 0.0, 0.0]}
controller: {type: gcnet, model: hover_adaptive, mode: timed, targets: track, switch_period: 4.0}
