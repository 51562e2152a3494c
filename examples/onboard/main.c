/* examples/onboard/main.c: what a flight controller does with an exported G&CNet.
 *
 * Each control period (2 ms at 500 Hz): read the state estimate and the measured rotor speeds,
 * make the network's input (the state relative to the target, as hover_nominal.h lists it),
 * call the network, and write the four rotor speed commands to the motor drivers. Here the
 * "drivers" are stdin and stdout, so that a test can feed it states and read its commands:
 *
 *   in:  one line per period: x y z vx vy vz phi theta psi p q r w1 w2 w3 w4
 *        (world NED position [m] and velocity [m/s], ZYX Euler [rad], FRD body rates [rad/s],
 *        measured rotor speeds [rpm]: the firmware's estimator and ESC telemetry)
 *   out: one line per period: rpm1 rpm2 rpm3 rpm4 (commands, rotors 1 FL, 2 FR, 3 BR, 4 BL),
 *        and "failsafe" at the end of the line when the state was unusable.
 *
 * Build: make -C examples/onboard   (or: cc -std=c99 -Wall -Wextra -Werror -O2
 *        -I src/gcnet_controller/gcnet_controller/models -o onboard examples/onboard/main.c
 *        src/gcnet_controller/gcnet_controller/models/hover_nominal.c -lm)
 * Run:   echo "0 0 -1.5 0 0 0 0 0 0 0 0 0 7497 7497 7497 7497" | examples/onboard/onboard
 */
#include <math.h>
#include <stdio.h>

#include "hover_nominal.h"

/* the hover target: 1.5 m above the origin (NED: z down), heading north */
static const float TARGET[3] = {0.0f, 0.0f, -1.5f};
static const float TARGET_YAW = 0.0f;

/* Failsafe: the Bebop model's hover-trim speed sqrt(g / (4 kw)) on every rotor (config/bebop.yaml:
   gravity 9.81 m/s^2, kw 4.36301076e-08 m/(s^2 rpm^2)), thrust that carries the weight with no
   attitude action, as the ROS node commands when its inputs are bad. */
#define HOVER_TRIM_RPM 7497.41f

struct vehicle_state {
  float pos[3], vel[3], euler[3], rates[3], rotor_rpm[4];
};

/* driver stand-in: the estimator's latest state; 0 when there is none (end of input) */
static int read_state(struct vehicle_state *s)
{
  float *f[16];
  int i;
  for (i = 0; i < 3; ++i) {
    f[i] = &s->pos[i];
    f[3 + i] = &s->vel[i];
    f[6 + i] = &s->euler[i];
    f[9 + i] = &s->rates[i];
  }
  for (i = 0; i < 4; ++i) f[12 + i] = &s->rotor_rpm[i];
  for (i = 0; i < 16; ++i)
    if (scanf("%f", f[i]) != 1) return 0;
  return 1;
}

/* driver stand-in: the ESCs' speed set-points */
static void write_rotor_speeds(const float rpm[4], int failsafe)
{
  printf("%.9g %.9g %.9g %.9g%s\n", rpm[0], rpm[1], rpm[2], rpm[3], failsafe ? " failsafe" : "");
}

static float wrap_pi(float a)
{
  const float pi = 3.14159265358979f;
  while (a > pi) a -= 2.0f * pi;
  while (a < -pi) a += 2.0f * pi;
  return a;
}

/* one control period: state -> rotor speed commands [rpm]; returns 1 for the failsafe */
static int control_step(const struct vehicle_state *s, float rpm[4])
{
  float x[GCNET_HOVER_NOMINAL_N_IN];
  int i, finite = 1;
  for (i = 0; i < 3; ++i) {
    x[i] = s->pos[i] - TARGET[i];      /* position relative to the target (a hover model's frame
                                          is the world's; a waypoint model's is also turned by
                                          minus the target yaw: see its header) */
    x[3 + i] = s->vel[i];
    x[9 + i] = s->rates[i];
  }
  x[6] = s->euler[0];
  x[7] = s->euler[1];
  x[8] = wrap_pi(s->euler[2] - TARGET_YAW);
  for (i = 0; i < 4; ++i) x[12 + i] = s->rotor_rpm[i];
  for (i = 0; i < GCNET_HOVER_NOMINAL_N_IN; ++i) finite = finite && isfinite(x[i]);
  if (!finite) {   /* never turn garbage into a command */
    for (i = 0; i < 4; ++i) rpm[i] = HOVER_TRIM_RPM;
    return 1;
  }
  gcnet_hover_nominal_rpm(x, rpm);   /* ~31 k multiply-adds, 1.4 kB of stack, no allocation */
  return 0;
}

int main(void)
{
  struct vehicle_state s;
  float rpm[4];
  while (read_state(&s)) {
    const int failsafe = control_step(&s, rpm);
    write_rotor_speeds(rpm, failsafe);
  }
  return 0;
}
