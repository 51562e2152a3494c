# Offline scenarios of SPEC section 2: the one place of their sampling boxes, targets and limits.
# Box entries are [low, high] per state; angles may be written as expressions of pi
# ("2*pi/9"); "limits" for a rotor means the scenario's rotor limits [w_min, w_max].
# Units: m, m/s, rad, rad/s, rpm, N m (as quad_model.state).
scenarios:
  hover_nominal:
    target: hover
    rotor_limits: hover
    adaptive: false
    box: &hover_box
      x: [-5, 5]
      y: [-5, 5]
      z: [-1, 1]
      vx: [-0.5, 0.5]
      vy: [-0.5, 0.5]
      vz: [-0.5, 0.5]
      phi: ["-2*pi/9", "2*pi/9"]
      theta: ["-2*pi/9", "2*pi/9"]
      psi: ["-pi", "pi"]
      p: [-1, 1]
      q: [-1, 1]
      r: [-1, 1]
      w1: limits
      w2: limits
      w3: limits
      w4: limits
  hover_adaptive:
    target: hover
    rotor_limits: hover
    adaptive: true
    box:
      <<: *hover_box
      Mx_ext: [-0.04, 0.04]
      My_ext: [-0.04, 0.04]
      Mz_ext: [-0.01, 0.01]
  waypoint_adaptive:
    target: waypoint
    rotor_limits: waypoint
    adaptive: true
    box:
      x: [-5, -2]
      y: [-1, 1]
      z: [-0.5, 0.5]
      vx: [-0.5, 5]
      vy: [-3, 3]
      vz: [-1, 1]
      phi: ["-2*pi/9", "2*pi/9"]
      theta: ["-2*pi/9", "2*pi/9"]
      psi: ["-pi/3", "pi/3"]
      p: [-1, 1]
      q: [-1, 1]
      r: [-1, 1]
      w1: limits
      w2: limits
      w3: limits
      w4: limits
      Mx_ext: [-0.04, 0.04]
      My_ext: [-0.04, 0.04]
      Mz_ext: [-0.01, 0.01]
# Targets (SPEC section 2). Hover: rest at the origin with zero derivatives at T.
# Waypoint: pass the origin with heading psi and velocity along it, speed free.
targets:
  hover: {}
  waypoint:
    psi: "pi/4"
# Path constraint on roll and pitch at every node and midpoint.
max_tilt: "80*pi/180"
