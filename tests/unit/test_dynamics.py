"""Physics checks of the Bebop model: trim, free fall, moment signs, kinematics, integrators."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from quad_model import hover_command, hover_rpm, hover_state, specific_force, state_derivative
from quad_model.dynamics import model_moments
from quad_model.frames import (body_velocity, euler_rates, euler_to_quat, quat_to_euler,
                               rotation_matrix)
from quad_model.integrators import euler_step, rk4_step
from quad_model.units import rad_s_to_rpm, rpm_to_rad_s


def test_hover_rpm(params):
    assert hover_rpm(params) == pytest.approx(np.sqrt(9.81 / (4 * 4.36301076e-08)))
    assert abs(hover_rpm(params) - 7497) < 1.0


@pytest.mark.parametrize("name", ["hover", "waypoint"])
def test_hover_is_an_equilibrium(params, name):
    lim = params.limits(name)
    u = hover_command(params, lim)
    assert u == pytest.approx(0.5, abs=0.01)
    # a second of hover costs sum(u^2) ~ 1
    assert 4 * u * u == pytest.approx(1.0, abs=0.02)
    x = hover_state(params, position=(1.0, -2.0, -1.5), yaw=0.7)
    dx = state_derivative(x, np.full(4, u), params, lim)
    assert np.max(np.abs(dx)) < 1e-9


def test_free_fall_at_minimum_rotor_speed(params):
    lim = params.limits("hover")
    x = hover_state(params)
    x[12:16] = 0.0
    dx = state_derivative(x, np.zeros(4), params, lim)
    assert dx[5] == pytest.approx(9.81)
    np.testing.assert_allclose(dx[[3, 4, 9, 10, 11]], 0.0, atol=1e-12)
    # rotors spin up towards w_min at rate (w_min - w) / tau
    np.testing.assert_allclose(dx[12:16], lim.w_min / params.tau)
    x[12:16] = lim.w_min
    dx = state_derivative(x, np.zeros(4), params, lim)
    assert dx[5] == pytest.approx(9.81 - 4 * params.kw * lim.w_min ** 2)
    assert dx[5] > 0  # below hover thrust it falls (NED z grows)


def _moments(params, w, w_dot=None, vb=None, r=0.0):
    w_dot = np.zeros(4) if w_dot is None else w_dot
    vb = np.zeros(3) if vb is None else vb
    return model_moments(np.asarray(w, float), np.asarray(w_dot, float), vb, r, params)


def test_moment_signs_follow_rotor_layout(params):
    base = np.full(4, 7000.0)
    up = 200.0
    # rotors 1 (front-left) and 4 (back-left) faster -> roll right (positive Mx)
    assert _moments(params, base + up * np.array([1, 0, 0, 1]))[0] > 0
    # rotors 1 and 2 (front) faster -> nose up (positive My)
    assert _moments(params, base + up * np.array([1, 1, 0, 0]))[1] > 0
    # rotors 2 and 4 faster -> positive yaw moment (they spin the other way)
    assert _moments(params, base + up * np.array([0, 1, 0, 1]))[2] > 0
    # accelerating rotors 2 and 4 also yaws positive (kr2 term)
    assert _moments(params, base, w_dot=np.array([0, 1000.0, 0, 1000.0]))[2] > 0
    # yaw rate is damped
    assert _moments(params, base, r=1.0)[2] == pytest.approx(-params.krr)
    # body velocity terms: kpv < 0, kqv > 0
    assert _moments(params, base, vb=np.array([0, 1.0, 0]))[0] == pytest.approx(params.kpv)
    assert _moments(params, base, vb=np.array([1.0, 0, 0]))[1] == pytest.approx(params.kqv)
    np.testing.assert_allclose(_moments(params, base), 0.0, atol=1e-15)


def test_drag_opposes_body_velocity(params):
    x = hover_state(params)
    x[3:6] = [2.0, -1.0, 0.5]
    f = specific_force(x, params)
    assert f[0] < 0 and f[1] > 0
    x2 = hover_state(params)
    assert f[2] < specific_force(x2, params)[2]  # descending and moving: more upward force


def test_rotation_matches_scipy():
    rng = np.random.default_rng(0)
    e = rng.uniform([-1, -1, -3], [1, 1, 3], size=(50, 3))
    ref = Rotation.from_euler("ZYX", e[:, ::-1]).as_matrix()
    np.testing.assert_allclose(rotation_matrix(e), ref, atol=1e-12)
    v = rng.normal(size=(50, 3))
    np.testing.assert_allclose(body_velocity(e, v), np.einsum("bji,bj->bi", ref, v), atol=1e-12)
    np.testing.assert_allclose(quat_to_euler(euler_to_quat(e)), e, atol=1e-12)


def test_euler_kinematics_against_scipy_small_step():
    """Rotating by the body rates for a small dt must move the Euler angles by rates * dt."""
    rng = np.random.default_rng(1)
    dt = 1e-6
    for _ in range(20):
        e = rng.uniform([-1, -1, -3], [1, 1, 3])
        omega = rng.uniform(-2, 2, 3)
        r0 = Rotation.from_euler("ZYX", e[::-1])
        r1 = r0 * Rotation.from_rotvec(omega * dt)  # body-frame increment
        e1 = r1.as_euler("ZYX")[::-1]
        np.testing.assert_allclose((e1 - e) / dt, euler_rates(e, omega), rtol=1e-4, atol=1e-4)


def test_rk4_is_fourth_order(params):
    """Error at T against a fine reference shrinks 16x when dt halves (Euler: 2x)."""
    lim = params.limits("hover")
    x0 = hover_state(params, position=(0, 0, -1))
    x0[6:12] = [0.2, -0.1, 0.3, 0.5, -0.4, 0.2]
    x0[12:16] = [7000, 8000, 7500, 7200]
    u = np.array([0.6, 0.4, 0.55, 0.45])

    def f(x):
        return state_derivative(x, u, params, lim)

    def simulate(step, dt, t_end=0.2):
        x = x0.copy()
        for _ in range(int(round(t_end / dt))):
            x = step(f, x, dt)
        return x

    ref = simulate(rk4_step, 1e-4)
    errs = [np.linalg.norm((simulate(rk4_step, dt) - ref)[:12]) for dt in (0.02, 0.01)]
    assert 2 ** 3.5 < errs[0] / errs[1] < 2 ** 4.5
    errs_e = [np.linalg.norm((simulate(euler_step, dt) - ref)[:12]) for dt in (0.004, 0.002)]
    assert 1.6 < errs_e[0] / errs_e[1] < 2.4


def test_adaptive_state_carries_constant_moment(params):
    lim = params.limits("hover")
    x = hover_state(params)
    m = np.array([0.01, -0.02, 0.005])
    xa = np.concatenate([x, m])
    u = np.full(4, hover_command(params, lim))
    dxa = state_derivative(xa, u, params, lim)
    dx = state_derivative(x, u, params, lim, m_ext=m)
    np.testing.assert_allclose(dxa[:16], dx)
    np.testing.assert_allclose(dxa[16:], 0.0)
    np.testing.assert_allclose(dx[9:12], m / params.inertia)
    with pytest.raises(ValueError, match="19"):
        state_derivative(xa, u, params, lim, m_ext=m)
    with pytest.raises(ValueError, match="16 or 19"):
        state_derivative(x[:12], u, params, lim)


def test_unit_conversions():
    assert rpm_to_rad_s(60.0) == pytest.approx(2 * np.pi)
    np.testing.assert_allclose(rad_s_to_rpm(rpm_to_rad_s(np.array([5000.0, 7497.0]))), [5000.0, 7497.0])


def test_single_vehicle_path_matches_numpy(params):
    from quad_model.frames import euler_to_quat_one, quat_to_euler_one
    from quad_model.integrators import rk4_step
    from quad_model.single import body_velocity_one, rk4_step_one, specific_force_one

    lim = params.limits("hover")
    rng = np.random.default_rng(5)
    for _ in range(10):
        x = hover_state(params)
        x[3:12] += rng.uniform(-1, 1, 9)
        x[12:16] += rng.uniform(-500, 500, 4)
        u = rng.uniform(0, 1, 4)
        m = rng.uniform(-0.02, 0.02, 3)
        ref = rk4_step(lambda s: state_derivative(s[None], u[None], params, lim, m[None, :] * np.ones((2, 3))[:1],
                                                  0.9 * np.ones(1))[0], x, 1e-3)
        np.testing.assert_allclose(rk4_step_one(x.tolist(), u.tolist(), params, lim, m.tolist(), 0.9, 1e-3), ref,
                                   rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(body_velocity_one(x.tolist()), body_velocity(x[6:9], x[3:6]), atol=1e-12)
        np.testing.assert_allclose(specific_force_one(x.tolist(), params), specific_force(x, params), atol=1e-12)
        np.testing.assert_allclose(euler_to_quat_one(*x[6:9]), euler_to_quat(x[6:9]), atol=1e-12)
        np.testing.assert_allclose(quat_to_euler_one(*euler_to_quat(x[6:9])), x[6:9], atol=1e-12)
