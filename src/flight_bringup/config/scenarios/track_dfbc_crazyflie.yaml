base: defaults
description: the DFBC (minimum snap + INDI) flies the Crazyflie 2.1 on the track at its scale (2 x 1.5 m, half the Bebop's, 1.5 m up), 4 laps of the 10-lap 40 s plan; the gains of dfbc.yaml, the model of vehicles/crazyflie.yaml
vehicle: crazyflie
rotor_limits: waypoint
# the experiments' 4 x 3 m corners (dfbc.yaml) moved halfway to the centre
track_offset: [[1.0, 0.75, 0.0], [-1.0, 0.75, 0.0], [-1.0, -0.75, 0.0], [1.0, -0.75, 0.0]]
controller: {type: dfbc, laps_flown: 4, params: {alpha: 1.0}}
