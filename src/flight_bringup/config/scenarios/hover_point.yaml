base: defaults
description: nominal hover G&CNet holding one point for 5 s (the quickest real flight)
duration: 5.0
rotor_limits: hover
controller: {type: gcnet, model: hover_nominal, mode: timed, targets: [[0.0, 0.0, -1.5]], switch_period: 4.0}
