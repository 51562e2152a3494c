# flight-run scenarios/example_hover.yaml: the template's controller holding a point, starting
# 0.5 m away from it (keys: docs/scenario_keys.md of the flight stack)
base: defaults
description: example_controller holding a point for 5 s
duration: 5.0
rotor_limits: hover
start: {position: [0.5, -0.4, -1.2]}
controller: {type: example, target: [0.0, 0.0, -1.5]}
