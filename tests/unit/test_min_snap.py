"""Minimum-snap planner (dfbc_indi.min_snap): constraints, optimality, time scaling, errors."""
import math

import numpy as np
import pytest
from scipy.linalg import null_space

from dfbc_indi.min_snap import (PlannerOptions, PlanningError, TrackSpec, _eval_all, constraint_system,
                                load_config, plan_min_snap, plan_track, planner_from_config,
                                track_from_config)

CFG = load_config()
TRACK = track_from_config(CFG)
OPTIONS = planner_from_config(CFG)


@pytest.fixture(scope="module")
def full_plan():
    """The paper's case from config/dfbc.yaml: 10 laps in 40 s."""
    return plan_track(TRACK, OPTIONS)


def short_track(laps=2, total=8.0):
    return TrackSpec(TRACK.corners, laps, total, TRACK.start_yaw, TRACK.first_yaw, TRACK.yaw_step)


def test_config_is_the_papers_track():
    assert TRACK.laps == 10 and TRACK.total_time == 40.0
    c = TRACK.corners
    sides = np.linalg.norm(np.diff(np.vstack([c, c[:1]]), axis=0), axis=1)
    np.testing.assert_allclose(sides, [4.0, 3.0, 4.0, 3.0])
    assert np.all(np.abs(c[:, :2]) < 5.0) and np.all(c[:, 2] < 0)    # inside the arena, above the floor
    wp, yaw = TRACK.waypoints()
    assert wp.shape == (41, 3)
    assert yaw[0] == 0.0
    np.testing.assert_allclose(np.degrees(yaw[1:]), 45.0 + 90.0 * np.arange(40))


def _sides(traj, i):
    """Derivatives 0..4 of x, y, z and 0..2 of psi at the end of segment i and the start of i+1."""
    h = np.diff(traj.breaks)
    left = _eval_all(traj.coeffs_pos[:, [i], :], np.array([1.0]), h[[i]], 5)
    right = _eval_all(traj.coeffs_pos[:, [i + 1], :], np.array([0.0]), h[[i + 1]], 5)
    yl = _eval_all(traj.coeffs_yaw[None, [i], :], np.array([1.0]), h[[i]], 3)
    yr = _eval_all(traj.coeffs_yaw[None, [i + 1], :], np.array([0.0]), h[[i + 1]], 3)
    return np.array(left)[..., 0], np.array(right)[..., 0], np.array(yl)[..., 0, 0], np.array(yr)[..., 0, 0]


def test_every_constraint_holds(full_plan):
    traj = full_plan
    smp = traj.sample(traj.breaks)
    np.testing.assert_allclose(smp.pos, traj.waypoints, atol=1e-9)
    np.testing.assert_allclose(smp.yaw, traj.yaws, atol=1e-9)
    # start at hover: v = a = jerk = 0, yaw rate 0
    for name in ("vel", "acc", "jerk"):
        np.testing.assert_allclose(getattr(smp, name)[0], 0.0, atol=1e-9)
    assert abs(smp.yaw_rate[0]) < 1e-9
    # later waypoints: vz = 0 and velocity along the heading, forwards
    inner = traj.sample(traj.breaks[1:] - 1e-12)
    heading = np.stack([np.cos(traj.yaws[1:]), np.sin(traj.yaws[1:])], axis=1)
    cross = inner.vel[:, 1] * heading[:, 0] - inner.vel[:, 0] * heading[:, 1]
    along = np.sum(inner.vel[:, :2] * heading, axis=1)
    np.testing.assert_allclose(cross, 0.0, atol=1e-7)
    np.testing.assert_allclose(inner.vel[:, 2], 0.0, atol=1e-7)
    assert np.all(along > 1.0), along.min()           # the track is flown at speed, not stop-and-go
    # continuity at every join: position through snap, yaw through psi''
    for i in range(traj.n_segments - 1):
        left, right, yl, yr = _sides(traj, i)
        scale = np.maximum(1.0, np.abs(left))
        np.testing.assert_allclose(left / scale, right / scale, atol=1e-7, err_msg=f"join {i + 1}")
        np.testing.assert_allclose(yl, yr, atol=1e-7, err_msg=f"yaw join {i + 1}")
    # and not beyond: a degree-7 optimum generally jumps in the 5th derivative somewhere
    assert traj.options.degree == 7


def test_snap_cost_is_minimal_over_the_feasible_set():
    track = short_track(laps=1, total=5.0)
    wp, yaw = track.waypoints()
    traj = plan_track(track, OPTIONS)
    durations = np.diff(traj.breaks)
    Q, A, b, lay = constraint_system(wp, yaw, durations, OPTIONS)
    c = np.concatenate([traj.coeffs_pos.reshape(3, -1).ravel(), traj.coeffs_yaw.ravel()])
    assert np.max(np.abs(A @ c - b)) < 1e-8
    Qd = Q.toarray()
    assert math.isclose(c @ Qd @ c, traj.cost, rel_tol=1e-9)
    N = null_space(A.toarray())
    assert N.shape[1] > 0
    # stationarity on the feasible set, and strictly higher cost at random feasible neighbours
    assert np.max(np.abs(N.T @ (Qd @ c))) < 1e-6 * max(1.0, traj.cost)
    rng = np.random.default_rng(0)
    for scale in (1e-4, 1e-2, 1.0):
        for _ in range(20):
            c2 = c + N @ (scale * rng.standard_normal(N.shape[1]))
            assert np.max(np.abs(A @ c2 - b)) < 1e-7
            assert c2 @ Qd @ c2 > traj.cost


def test_optimized_allocation_beats_distance_allocation(full_plan):
    dist = plan_track(TRACK, PlannerOptions(**{**OPTIONS.__dict__, "allocation": "distance"}))
    assert OPTIONS.allocation == "optimized"
    assert full_plan.cost < 0.5 * dist.cost
    assert math.isclose(full_plan.duration, 40.0)


@pytest.mark.parametrize("allocation, tol", [("distance", 1e-8), ("optimized", 1e-4)])
def test_alpha_scaling_equals_replanning(allocation, tol):
    opts = PlannerOptions(**{**OPTIONS.__dict__, "allocation": allocation})
    alpha = 1.3
    base = plan_track(short_track(2, 8.0), opts)
    fast = plan_track(short_track(2, 8.0 / alpha), opts)
    t = np.linspace(0.0, 8.0 / alpha, 301)
    a, b = base.sample(t, alpha), fast.sample(t)
    for name in ("pos", "vel", "acc", "jerk", "snap", "yaw", "yaw_rate", "yaw_acc"):
        x, y = getattr(a, name), getattr(b, name)
        np.testing.assert_allclose(x, y, atol=tol * max(1.0, np.abs(y).max()), err_msg=name)
    np.testing.assert_allclose(base.lap_times(alpha), fast.lap_times(), rtol=1e-6)


def test_sample_holds_outside_the_plan(full_plan):
    smp = full_plan.sample(np.array([-1.0, 100.0]))
    np.testing.assert_allclose(smp.pos[0], full_plan.waypoints[0])
    np.testing.assert_allclose(smp.pos[1], full_plan.waypoints[-1])
    assert np.all(smp.vel == 0) and np.all(smp.acc == 0)


def test_bad_requests_are_named():
    wp = np.array([[0.0, 0, -1], [2.0, 0, -1], [2.0, 2.0, -1]])
    with pytest.raises(PlanningError, match="yaws must have shape"):
        plan_min_snap(wp, np.zeros(2), 4.0)
    with pytest.raises(PlanningError, match="coincide"):
        plan_min_snap(np.array([[0.0, 0, -1], [0.0, 0, -1]]), np.zeros(2), 2.0)
    with pytest.raises(PlanningError, match="total_time"):
        plan_min_snap(wp, np.zeros(3), -1.0)
    # flying +x while the heading at the waypoint points -x: the velocity must point backwards
    with pytest.raises(PlanningError, match="against the yaw at waypoint"):
        plan_min_snap(np.array([[0.0, 0, -1], [3.0, 0, -1]]), np.array([0.0, math.pi]), 2.0)
    with pytest.raises(PlanningError, match="allocation"):
        PlannerOptions(allocation="magic")
    with pytest.raises(PlanningError, match="unknown key"):
        planner_from_config({"planner": {"mu_snap": 1.0}})
    with pytest.raises(PlanningError, match="alpha"):
        plan_min_snap(wp[:2], np.zeros(2), 4.0).sample(1.0, alpha=0.0)
