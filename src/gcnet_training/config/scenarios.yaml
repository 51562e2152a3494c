# Offline scenarios of SPEC section 2: the one place of their sampling boxes, targets and limits.
# Box entries are [low, high] per state; angles may be written as expressions of pi
# ("2*pi/9"); "limits" for a rotor means the scenario's rotor limits [w_min, w_max].
# Units: m, m/s, rad, rad/s, rpm, N m (as quad_model.state).
# "regions" name smaller boxes of a scenario (same target, limits and inputs) whose entries
# replace those of "box": "near" samples the neighbourhood of the hover target, where a
# network must hold position. Uniform samples of the full box almost never start there
# (a 1.2 x 1.2 x 0.6 m cube is 0.04% of it) and the optimal trajectories enter it along
# a thin set of directions only, so a network trained on the full box alone does not
# learn the feedback that holds hover (measured: it settles 0.2 m off the target).
# "rest" samples hover-to-hover starts: at rest, level, rotors near trim, anywhere in the
# box; the uniform box starts almost every trajectory tumbling with random rotor speeds,
# and networks trained on it alone overshoot a 4 m leg from rest by 1.8 m (measured).
# Rotor speeds written as numbers are the rotor_reference vehicle's (the regions' boxes about its
# hover trim); posed for another vehicle they are scaled by its hover rpm over the reference's
# (the Crazyflie's near box about its own trim, within its own limits).
rotor_reference: bebop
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
    regions:
      near: &hover_near
        x: [-0.6, 0.6]
        y: [-0.6, 0.6]
        z: [-0.3, 0.3]
        vx: [-0.4, 0.4]
        vy: [-0.4, 0.4]
        vz: [-0.3, 0.3]
        phi: [-0.2, 0.2]
        theta: [-0.2, 0.2]
        psi: [-0.3, 0.3]
        p: [-0.5, 0.5]
        q: [-0.5, 0.5]
        r: [-0.5, 0.5]
        w1: [6500, 8500]
        w2: [6500, 8500]
        w3: [6500, 8500]
        w4: [6500, 8500]
      rest: &hover_rest
        vx: [-0.1, 0.1]
        vy: [-0.1, 0.1]
        vz: [-0.1, 0.1]
        phi: [-0.05, 0.05]
        theta: [-0.05, 0.05]
        p: [-0.1, 0.1]
        q: [-0.1, 0.1]
        r: [-0.1, 0.1]
        w1: [7200, 7800]
        w2: [7200, 7800]
        w3: [7200, 7800]
        w4: [7200, 7800]
  hover_adaptive:
    target: hover
    rotor_limits: hover
    adaptive: true
    box:
      <<: *hover_box
      Mx_ext: [-0.04, 0.04]
      My_ext: [-0.04, 0.04]
      Mz_ext: [-0.01, 0.01]
    regions:
      near: *hover_near   # M_ext keeps the full box's range
      rest: *hover_rest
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
# Waypoint: pass the origin with heading psi and velocity along it, speed free above a floor.
# min_vx makes SPEC's strict vx > 0 a bound: with vx >= 0 a fifth of the energy-optimal passes
# are (nearly) stops (pass speed < 0.5 m/s), where the velocity direction the pass is judged
# on is undefined; vx >= 1 m/s means a pass at 1.41 m/s at least (vy = vx).
targets:
  hover: {}
  waypoint:
    psi: "pi/4"
    min_vx: 1.0
# Path constraint on roll and pitch at every node and midpoint.
max_tilt: "80*pi/180"
