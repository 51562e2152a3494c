base: defaults
description: nominal hover G&CNet, 3 x 4 m hover-to-hover rectangle, ideal plant, 2 laps
duration: 32.0
rotor_limits: hover
controller: {type: gcnet, model: hover_nominal, mode: timed, targets: track, switch_period: 4.0}
