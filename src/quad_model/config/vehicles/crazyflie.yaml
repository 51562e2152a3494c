# Bitcraze Crazyflie 2.1 (stock brushed 7x16 mm motors, 45 mm propellers) in the model structure of
# SPEC section 1, derived from published system identification. The derivation of every number, its
# source and what is assumed where no figure exists: docs/model.md, "The Crazyflie 2.1, derived".
# Sources:
#   [F]  J. Foerster, "System Identification of the Crazyflie 2.0 Nano Quadrocopter", BSc thesis,
#        ETH Zurich (IDSC), 2015: inertia, rotor drag, thrust-to-torque ratio.
#   [L]  C. Luis, J. Le Ny, "Design of a Trajectory Tracking Controller for a Nanoquadcopter",
#        arXiv:1608.05786, 2016 (from [F]'s data): thrust coefficient CT [N/rpm^2], PWM-to-rpm map.
#   [B]  Bitcraze: Crazyflie 2.1 datasheet (27 g, 92 mm motor to motor) and crazyflie-firmware
#        power_distribution_quadrotor.c (arm 0.046 m, thrustToTorque 0.005964552 m, motor spin senses).
# Same units and rotor order as bebop.yaml (1 front-left, 2 front-right, 3 back-right, 4 back-left).
name: crazyflie
description: Bitcraze Crazyflie 2.1, derived from Foerster 2015 and Luis & Le Ny 2016 (docs/model.md)
gravity: 9.81            # m/s^2, NED +z
kx: 3.55988990e-06       # 1/(rpm s)      = Kaero_xy (2 pi / 60) / m, Kaero_xy = 9.1785e-7 kg/rad [F]
ky: 3.55988990e-06       # 1/(rpm s)      same: [F] identified one in-plane coefficient
kw: 1.16970370e-08       # m/(s^2 rpm^2)  = CT / m, CT = 3.1582e-10 N/rpm^2 [L], m below
kz: 3.99913109e-06       # 1/(rpm s)      = Kaero_z (2 pi / 60) / m, Kaero_z = 10.311e-7 kg/rad [F]
kh: 0.0                  # 1/m            no identified figure: taken as zero (docs/model.md)
Ix: 1.6571710e-05        # kg m^2  [F] (diagonal of the identified tensor; products of inertia <= 1.8e-6 dropped)
Iy: 1.6655602e-05        # kg m^2  [F]
Iz: 2.9261652e-05        # kg m^2  [F]
kp: 1.02726493e-11       # N m / rpm^2    = CT l / sqrt(2), l = 0.046 m [B]
kpv: 0.0                 # N m s / m      no identified figure (blade flapping): zero
kq: 1.02726493e-11       # N m / rpm^2    = CT l / sqrt(2) (symmetric frame)
kqv: 0.0                 # N m s / m      no identified figure: zero
kr1: 5.45524211e-08      # N m / rpm      = 2 CQ w_hover, CQ = 0.005964552 m x CT [F][B], w_hover = 14480 rpm
kr2: 0.0                 # N m s / rpm    rotor inertia not published: zero (docs/model.md)
krr: 0.0                 # N m s          no identified yaw-rate damping: zero
tau: 0.03                # s              ASSUMED: no identified time constant found (docs/model.md)
mass: 0.027              # kg             [B] datasheet, [F]; a flown one with markers/decks is 30-34 g
arm_length: 0.046        # m              centre to rotor axis [B]; used only in the derivation of kp, kq
rotor_limits:            # rpm
  hover: [9500.0, 19500.0]      # ASSUMED: hover 14480 rpm +- 5000, u_hover ~ 0.5 as for the Bebop
  waypoint: [4070.0, 21666.0]   # [L] rpm = 0.2685 PWM + 4070.3 over PWM 0..65535: the whole range
