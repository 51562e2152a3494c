base: defaults
description: adaptive waypoint G&CNet through the 4 x 3 m track (gates switched within 1.2 m), about 4 laps
duration: 20.0
rotor_limits: waypoint
controller: {type: gcnet, model: waypoint_adaptive, mode: gates, targets: track}
