# Parrot Bebop 1: the identified model of Ferede et al. (SPEC section 1; paper/000_*.txt). The one source
# of these numbers: every part of the project (plant, OCP, controllers, tests) loads them from here.
# Schema: quad_model.vehicle.VehicleFile (docs/model.md, "Your own quadrotor: the vehicle file").
# All k coefficients act on rotor speeds in rpm; forces are mass-normalized (specific forces, m/s^2),
# moments are in N m and act with the inertia below.
name: bebop
description: Parrot Bebop 1, identified by Ferede et al. (End-to-end neural network based optimal quadcopter control)
gravity: 9.81            # m/s^2, NED +z
kx: 1.07933887e-05       # 1/(rpm s)      body-x drag per summed rotor speed
ky: 9.65250793e-06       # 1/(rpm s)
kw: 4.36301076e-08       # m/(s^2 rpm^2)  thrust
kz: 2.78628990e-05       # 1/(rpm s)      vertical drag
kh: 6.25501332e-02       # 1/m            lift from horizontal speed
Ix: 0.000906             # kg m^2
Iy: 0.001242
Iz: 0.002054
kp: 1.41193310e-09       # N m / rpm^2    roll moment
kpv: -7.97101848e-03     # N m s / m      roll moment from body vy
kq: 1.21601884e-09       # N m / rpm^2    pitch moment
kqv: 1.29263739e-02      # N m s / m      pitch moment from body vx
kr1: 2.57035545e-06      # N m / rpm      yaw moment from rotor speed
kr2: 4.10923364e-07      # N m s / rpm    yaw moment from rotor acceleration
krr: 8.12932607e-04      # N m s          yaw rate damping
tau: 0.06                # s              first-order rotor time constant
mass: 0.38               # kg  not part of the mass-normalized model; scales an added weight
rotor_limits:            # rpm, per problem (SPEC section 2)
  hover: [5000.0, 10000.0]
  waypoint: [3000.0, 12000.0]
