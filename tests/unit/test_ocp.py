"""Energy-optimal OCP: symbolic model = quad_model's, transcription, targets, symmetries, scenarios."""
import math

import numpy as np
import pytest

from gcnet_training.ocp import EnergyOptimalOCP, symbolic_dynamics
from gcnet_training.scenarios import OcpScenarioError, load_ocp_scenario, read_scenarios_file, ocp_scenario_from_mapping
from quad_model import hover_command, hover_rpm, hover_state, state_derivative

N_TEST = 20  # small grids keep the tests fast; the transcription is the same at N = 100


@pytest.fixture(scope="module")
def ocps():
    return {name: EnergyOptimalOCP(name, N_TEST)
            for name in ("hover_nominal", "hover_adaptive", "waypoint_adaptive")}


def test_casadi_dynamics_equal_numpy_dynamics(params):
    rng = np.random.default_rng(3)
    for lim_name in ("hover", "waypoint"):
        lim = params.limits(lim_name)
        f = symbolic_dynamics(params, lim)
        for _ in range(50):
            x = np.concatenate([rng.uniform(-3, 3, 6), rng.uniform(-1.2, 1.2, 3), rng.uniform(-3, 3, 3),
                                rng.uniform(lim.w_min, lim.w_max, 4)])
            u = rng.random(4)
            m = rng.uniform(-0.05, 0.05, 3)
            d_sym = np.asarray(f(x, u, m)).reshape(-1)
            d_np = state_derivative(x, u, params, lim, m_ext=m)
            np.testing.assert_allclose(d_sym, d_np, rtol=1e-12, atol=1e-9)
            d19 = state_derivative(np.concatenate([x, m]), u, params, lim)
            np.testing.assert_allclose(d_sym, d19[:16], rtol=1e-12, atol=1e-9)


def _hs_defects(sol, params, lim):
    """Hermite-Simpson residuals of a solution, recomputed with the numpy plant (physical units)."""
    x, u, T = sol.x, sol.u, sol.T
    nx = x.shape[1]
    f = state_derivative(x, u, params, lim)
    h = T / ((len(x) - 1) // 2)
    xk, xm, xn = x[0:-1:2], x[1::2], x[2::2]
    fk, fm, fn = f[0:-1:2], f[1::2], f[2::2]
    simpson = xn - xk - h / 6 * (fk + 4 * fm + fn)
    hermite = xm - 0.5 * (xk + xn) - h / 8 * (fk - fn)
    scale = np.ones(nx)
    scale[12:16] = 1e-4
    return np.max(np.abs(simpson * scale)), np.max(np.abs(hermite * scale))


def test_hover_state_stays_at_hover_trim(ocps, params):
    for name in ("hover_nominal", "hover_adaptive"):
        ocp = ocps[name]
        x0 = np.zeros(ocp.scenario.nx)
        x0[:16] = hover_state(params)
        sol = ocp.solve(x0)
        assert sol.success, sol.status
        np.testing.assert_allclose(sol.x[:, :16], np.broadcast_to(x0[:16], (2 * N_TEST + 1, 16)), atol=1e-6)
        np.testing.assert_allclose(sol.u, hover_command(params, ocp.lim), atol=1e-6)
        # nothing to do: the free final time goes to its lower bound, energy = T * sum(u^2)
        assert sol.T == pytest.approx(ocp.T_bounds[0], rel=1e-5)
        assert sol.energy == pytest.approx(sol.T * 4 * hover_command(params, ocp.lim) ** 2, rel=1e-6)


def _mirror(x):
    """Reflection y -> -y of a state (16 or 19): the Bebop model is symmetric under it, with the
    left and right rotors swapped (1 <-> 2, 3 <-> 4)."""
    m = np.array(x, dtype=float, copy=True)
    for i in (1, 4, 6, 8, 9, 11):  # y, vy, phi, psi, p, r
        m[..., i] = -m[..., i]
    m[..., 12:16] = x[..., [13, 12, 15, 14]]
    if x.shape[-1] == 19:
        m[..., 16] = -m[..., 16]
        m[..., 18] = -m[..., 18]
    return m


@pytest.mark.parametrize("name", ["hover_nominal", "hover_adaptive"])
def test_mirrored_initial_states_give_mirrored_solutions(ocps, name):
    ocp = ocps[name]
    rng = np.random.default_rng(11)
    for x0 in ocp.scenario.sample_uniform(rng, 2):
        a, b = ocp.solve(x0), ocp.solve(_mirror(x0))
        assert a.success and b.success
        assert b.T == pytest.approx(a.T, rel=1e-6)
        assert b.energy == pytest.approx(a.energy, rel=1e-6)
        scale = np.ones(ocp.scenario.nx)
        scale[12:16] = 1e-4
        np.testing.assert_allclose(b.x * scale, _mirror(a.x) * scale, atol=1e-5)
        np.testing.assert_allclose(b.u, a.u[:, [1, 0, 3, 2]], atol=1e-5)


@pytest.mark.parametrize("name", ["hover_nominal", "hover_adaptive", "waypoint_adaptive"])
def test_terminal_and_path_constraints_hold_on_every_solution(ocps, params, name):
    ocp = ocps[name]
    rng = np.random.default_rng(5)
    prev = None
    for x0 in ocp.scenario.sample_uniform(rng, 4):
        sol = ocp.solve(x0, warm_from=prev)
        assert sol.success, sol.status
        prev = sol
        assert np.max(np.abs(ocp.terminal_residual(sol.x[-1], sol.u[-1]))) < 1e-6
        np.testing.assert_allclose(sol.x[0], x0, atol=1e-9)
        assert np.all(np.abs(sol.x[:, 6:8]) <= ocp.scenario.max_tilt + 1e-8)
        assert np.all((sol.u >= 0.0) & (sol.u <= 1.0))
        # the transcription holds with the numpy plant too (independent of the CasADi graph)
        assert max(_hs_defects(sol, params, ocp.lim)) < 1e-6
        # energy is the Simpson integral of ||u||^2 on the stored samples (clipped into [0, 1] by ~1e-9)
        L = np.sum(sol.u ** 2, axis=1)
        h = sol.T / N_TEST
        assert sol.energy == pytest.approx(np.sum(h / 6 * (L[0:-1:2] + 4 * L[1::2] + L[2::2])), rel=1e-8)
        if name == "waypoint_adaptive":
            v = sol.x[-1, 3:6]
            # SPEC's vx > 0 as the scenario's floor (a pass, not a stop)
            assert ocp.scenario.target_min_vx == 1.0
            assert v[0] >= 1.0 - 1e-8 and v[1] == pytest.approx(v[0] * math.tan(math.pi / 4), abs=1e-6)
            assert sol.x[-1, 8] == pytest.approx(math.pi / 4, abs=1e-9)
        elif name == "hover_nominal":
            # zero moments and rotor rates at rest: the four rotors at the hover speed
            np.testing.assert_allclose(sol.x[-1, 12:16], hover_rpm(params), rtol=1e-6)


def test_adaptive_problem_with_zero_moment_is_the_nominal_problem(ocps):
    rng = np.random.default_rng(8)
    x16 = ocps["hover_nominal"].scenario.sample_uniform(rng, 1)[0]
    a = ocps["hover_nominal"].solve(x16)
    b = ocps["hover_adaptive"].solve(np.concatenate([x16, np.zeros(3)]))
    assert a.success and b.success
    assert b.energy == pytest.approx(a.energy, rel=1e-9)
    np.testing.assert_allclose(b.x[:, :16], a.x, rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(b.x[:, 16:], 0.0)
    np.testing.assert_allclose(b.u, a.u, atol=1e-8)


def test_external_moment_changes_the_solution(ocps):
    rng = np.random.default_rng(8)
    x16 = ocps["hover_nominal"].scenario.sample_uniform(rng, 1)[0]
    b = ocps["hover_adaptive"].solve(np.concatenate([x16, [0.04, -0.04, 0.01]]))
    a = ocps["hover_adaptive"].solve(np.concatenate([x16, np.zeros(3)]))
    assert b.success
    np.testing.assert_allclose(b.x[:, 16:], np.broadcast_to([0.04, -0.04, 0.01], (2 * N_TEST + 1, 3)))
    assert abs(b.energy - a.energy) > 1e-3
    # holding a roll moment at the end needs unequal rotors
    assert np.ptp(b.x[-1, 12:16]) > 100.0


def test_warm_start_from_a_neighbour_reaches_the_cold_optimum_in_fewer_iterations(ocps):
    ocp = ocps["hover_nominal"]
    rng = np.random.default_rng(21)
    x0 = ocp.scenario.sample_uniform(rng, 1)[0]
    first = ocp.solve(x0)
    x1 = x0 + 0.01 * (ocp.scenario.box_high - ocp.scenario.box_low) * rng.standard_normal(16)
    x1 = np.clip(x1, ocp.scenario.box_low, ocp.scenario.box_high)
    warm, cold = ocp.solve(x1, warm_from=first), ocp.solve(x1)
    assert warm.success and warm.warm and cold.success
    assert warm.energy == pytest.approx(cold.energy, rel=1e-6)
    assert warm.iterations < cold.iterations


def test_bad_inputs_give_clear_errors(ocps):
    with pytest.raises(ValueError, match="19 entries"):
        ocps["hover_adaptive"].solve(np.zeros(16))
    with pytest.raises(ValueError, match="finite"):
        ocps["hover_nominal"].solve(np.full(16, np.nan))
    with pytest.raises(ValueError, match="N"):
        EnergyOptimalOCP("hover_nominal", 1)
    with pytest.raises(OcpScenarioError, match="unknown scenario 'hover'"):
        load_ocp_scenario("hover")


def _broken(mutate):
    data, _ = read_scenarios_file()
    import copy

    data = copy.deepcopy(data)
    mutate(data)
    return data


@pytest.mark.parametrize("mutate, message", [
    (lambda d: d["scenarios"]["hover_nominal"]["box"].update(x=[5, -5]), r"scenarios.hover_nominal.box.x.*low <= high"),
    (lambda d: d["scenarios"]["hover_nominal"]["box"].pop("vz"), r"box' is missing 'vz'"),
    (lambda d: d["scenarios"]["hover_nominal"]["box"].update(q=[-1]), r"box.q' must be \[low, high\]"),
    (lambda d: d["scenarios"]["hover_nominal"]["box"].update(phi=["-pi", "import os"]), r"box.phi.*cannot read"),
    (lambda d: d["scenarios"]["hover_nominal"]["box"].update(theta=[-1.5, 1.5]), r"box.theta.*tilt limit"),
    (lambda d: d["scenarios"]["hover_nominal"]["box"].update(w1=[0, 10000]), r"box.w1.*rotor limits"),
    (lambda d: d["scenarios"]["hover_nominal"]["box"].update(Mx_ext=[0, 1]), r"unknown state.*Mx_ext"),
    (lambda d: d["scenarios"]["hover_nominal"].update(target="land"), r"hover_nominal.target"),
    (lambda d: d["scenarios"]["hover_nominal"].update(rotor_limits="race"), r"rotor_limits.*race"),
    (lambda d: d["targets"]["hover"].update(min_vx=1.0), r"targets.hover.min_vx' does not apply"),
])
def test_bad_scenario_boxes_name_the_key(params, mutate, message):
    with pytest.raises(OcpScenarioError, match=message):
        ocp_scenario_from_mapping("hover_nominal", _broken(mutate), params, "test.yaml")


def test_waypoint_speed_floor_is_checked_and_recorded(params):
    data = _broken(lambda d: d["targets"]["waypoint"].update(min_vx=-1))
    with pytest.raises(OcpScenarioError, match=r"targets.waypoint.min_vx' must be in \[0, 10\]"):
        ocp_scenario_from_mapping("waypoint_adaptive", data, params, "test.yaml")
    w = load_ocp_scenario("waypoint_adaptive")
    assert w.target_dict() == {"kind": "waypoint", "psi": pytest.approx(math.pi / 4), "min_vx": 1.0}
    assert "min_vx" not in load_ocp_scenario("hover_nominal").target_dict()


def test_scenarios_follow_spec_section_2():
    h = load_ocp_scenario("hover_adaptive")
    w = load_ocp_scenario("waypoint_adaptive")
    n = load_ocp_scenario("hover_nominal")
    assert (n.nx, h.nx, w.nx) == (16, 19, 19)
    assert (h.limits.w_min, h.limits.w_max, w.limits.w_min, w.limits.w_max) == (5000, 10000, 3000, 12000)
    assert h.box_dict()["phi"] == pytest.approx([-2 * math.pi / 9, 2 * math.pi / 9])
    assert h.box_dict()["psi"] == pytest.approx([-math.pi, math.pi])
    assert w.box_dict()["vx"] == [-0.5, 5.0] and w.box_dict()["psi"] == pytest.approx([-math.pi / 3, math.pi / 3])
    assert h.box_dict()["Mz_ext"] == [-0.01, 0.01] and w.target_psi == pytest.approx(math.pi / 4)
    np.testing.assert_array_equal(n.box_low, h.box_low[:16])


def test_near_region_is_a_smaller_box_of_the_same_problem():
    full = load_ocp_scenario("hover_adaptive")
    near = load_ocp_scenario("hover_adaptive", region="near")
    assert near.region == "near" and full.region == "full"
    assert (near.name, near.target, near.limits, near.nx) == (full.name, full.target, full.limits, full.nx)
    assert np.all(near.box_low >= full.box_low) and np.all(near.box_high <= full.box_high)
    assert np.all(near.box_high[:3] <= 0.6)                          # around the target
    np.testing.assert_array_equal(near.box_low[16:], full.box_low[16:])   # M_ext: the whole range
    with pytest.raises(OcpScenarioError, match="unknown region 'far'.*known: \\['full', 'near', 'rest'\\]"):
        load_ocp_scenario("hover_nominal", region="far")
    with pytest.raises(OcpScenarioError, match="unknown region 'near' of scenario 'waypoint_adaptive'"):
        load_ocp_scenario("waypoint_adaptive", region="near")


@pytest.mark.parametrize("mutate, message", [
    (lambda d: d["scenarios"]["hover_nominal"]["regions"].update(near={"x": [1, -1]}),
     r"regions.near.x.*low <= high"),
    (lambda d: d["scenarios"]["hover_nominal"]["regions"].update(near={"Mx_ext": [0, 1]}),
     r"regions.near' has unknown state.*Mx_ext"),
    (lambda d: d["scenarios"]["hover_nominal"]["regions"].update(near={"w2": [4000, 6000]}),
     r"regions.near.w2.*rotor limits"),
    (lambda d: d["scenarios"]["hover_nominal"]["regions"].update(full={"x": [0, 1]}), r"reserved"),
    (lambda d: d["scenarios"]["hover_nominal"].update(regions=[1, 2]), r"regions' must map"),
])
def test_bad_regions_name_the_key(params, mutate, message):
    with pytest.raises(OcpScenarioError, match=message):
        ocp_scenario_from_mapping("hover_nominal", _broken(mutate), params, "test.yaml", region="near")
