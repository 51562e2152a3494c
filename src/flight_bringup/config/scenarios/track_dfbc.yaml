base: defaults
description: DFBC (minimum snap + INDI) on the 4 x 3 m track, 4 laps of the 10-lap 40 s plan time-scaled by alpha
rotor_limits: waypoint
controller: {type: dfbc, laps_flown: 4, params: {alpha: 1.0}}
