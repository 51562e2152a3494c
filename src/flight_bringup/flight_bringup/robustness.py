"""``flight-robustness``: how large a reality gap of each kind each controller survives.

    flight-robustness sweep [--controllers hover_nominal,...] [--axes kw,tau,...] [--n 50] [--seeds 10]
    flight-robustness spot [--controllers ...] [--axes ...]     # graph spot checks of the maps swept
    flight-robustness report [--reports reports]

Each point of a map is one controller flown at one value of one gap axis (``quad_sim.gaps``: the
plant changes, the controller keeps the nominal model); the plant of a point is the one the ROS
plant flies for the same scenario overrides (``BatchPlant.from_overrides``), so graph spot checks
fly the same gap. Per point: success fraction, crashes, arrival or lap time and energy.

Controllers and how they are judged:
- ``hover_nominal``, ``hover_adaptive``: the hover G&CNets from ``n`` initial states drawn (fixed
  seed) from the ``near`` region of the hover problem's box, judged as ``gcnet-eval`` judges them
  (reach and hold within 0.1 m, 0.1 m/s and 5 deg by WINDOW + 2 s, held to the end).
- ``track_adaptive``: the adaptive waypoint G&CNet on the track (gates, as ``track_gcnet``),
  TRACK_LAPS laps within TRACK_DURATION from ``seeds`` start positions; success: the laps without a
  crash.
- ``dfbc_alpha_1.0``, ``dfbc_alpha_1.5``: the DFBC baseline on the track at that alpha from
  ``seeds`` start positions; success: the laps flown without a crash and never 0.5 m off the
  reference.
- ``dfbc_weight`` (not in the default list): the fifth claim's search. The DFBC with the side
  weight plus one gap (WEIGHT_GAPS), flown at every alpha of WEIGHT_ALPHAS; per point, the
  largest alpha that finishes and how the next one fails (which rotor sits at w_max, how long).

Sensing: the hover and track points of the batch axes fly on the true state at the graph's 500 Hz
(the EKF's error at the default noise is ~0.5 mm, ~1 cm/s, ~0.05 deg RMSE in graph flights), and
the adaptive networks get the moment the nominal model does not explain at each state, what an
ideal onboard moment estimator measures, delayed by the graph's estimator's 8 Hz Butterworth
filter (``estimator_lag``; without that lag the adaptive hover network held +30 % inertia in the
batch simulator and oscillated in the graph).
The axes that act through the estimator (mocap latency, sensor noise: ``Axis.estimator``) fly in
the graph's loop with the EKF and the moment estimator (``estimated_loop``), hover controllers
only; their vehicles start at rest at the initial states' positions and yaws, as the EKF starts.
Track start positions spread by DFBC_START_SPREAD (seed 0 exactly at the first corner); the
track flights are deterministic, so their seeds show how sensitive a point is to the start.

Points are written one JSON file each under ``--out`` (default out/robustness); a sweep run again
skips the points it has, so an interrupted sweep goes on where it stopped. Points are flown
``--chunk`` at a time in one batch (each with its own plant), ``--jobs`` batches at once in
worker processes (default: the cores), or on a Dask cluster (``--scheduler``), as the dataset
generation does. Spot checks go to ``<out>/spot`` (their bags to ``<out>/spot_bags``), also
resumable.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from quad_sim.gaps import AXES, BatchPlant

#: s, the hover window (the hold must start by WINDOW + 2 s; near-region optimal times are ~1-2 s)
WINDOW = 3.0
SEED = 20_261_216
HOVER_CONTROLLERS = {"hover_nominal": "hover_nominal", "hover_adaptive": "hover_adaptive"}
#: the DFBC baseline at these time scales of its plan (controller name -> alpha)
DFBC_CONTROLLERS = {"dfbc_alpha_1.0": 1.0, "dfbc_alpha_1.5": 1.5}
#: the adaptive waypoint G&CNet on the track (controller name -> model)
TRACK_CONTROLLERS = {"track_adaptive": "waypoint_adaptive"}
#: laps the track flights fly (as the DFBC's laps_flown) and the time they have for them [s]
TRACK_LAPS = 4
TRACK_DURATION = 24.0
CONTROLLERS = (*HOVER_CONTROLLERS, *TRACK_CONTROLLERS, *DFBC_CONTROLLERS)
#: the fifth claim's search: the DFBC with the side weight plus one gap, over WEIGHT_ALPHAS
WEIGHT_CONTROLLER = "dfbc_weight"
WEIGHT_ALPHAS = tuple(round(0.7 + 0.05 * i, 2) for i in range(22))        # 0.70 .. 1.75
#: the gaps it tries on top of the weight (axis -> values)
WEIGHT_GAPS = {"battery_sag": (0, 5, 10, 15, 20), "kw": (-10, -20), "tau": (2.0, 3.0), "cmd_delay": (2,),
               "mass": (20,), "inertia": (30,), "drag": (3.0,), "sag_kw": (5, 10, 15)}
#: m, spread of the DFBC's start position over its seeds (seed 0 starts exactly at the corner)
DFBC_START_SPREAD = 0.05


def hover_states(n: int, adaptive: bool, seed: int = SEED) -> np.ndarray:
    """(n, 16) initial states from the near region of the hover box (the same for every point)."""
    from gcnet_training.scenarios import load_scenario

    sc = load_scenario("hover_adaptive" if adaptive else "hover_nominal", region="near")
    return sc.sample_uniform(np.random.default_rng(seed), n)[:, :16]


def fly_points(controller: str, keys: list[tuple[str, float]], n: int, window: float = WINDOW) -> list[dict]:
    """Points (axis, value) of one controller's maps, flown together in one batch (each point's
    n vehicles with its own plant: ``BatchPlant.stack``) -> their figures (JSON-ready). A flight
    lasts window + 4 s; the batch simulator's cost is mostly per step, so stacking points is
    what makes a map cheap."""
    from gcnet_controller.models import model_path
    from gcnet_controller.policy import GcnetPolicy
    from gcnet_training.evaluate import fly
    from quad_model import load_params

    if controller in DFBC_CONTROLLERS:
        return fly_dfbc_points(controller, keys, n)
    if controller == WEIGHT_CONTROLLER:
        return fly_weight_points(keys, list(WEIGHT_ALPHAS))
    if controller in TRACK_CONTROLLERS:
        return fly_track_points(controller, keys, n)
    if controller not in HOVER_CONTROLLERS:
        raise ValueError(f"unknown controller {controller!r}; known: {list(CONTROLLERS)}")
    policy = GcnetPolicy.load(model_path(HOVER_CONTROLLERS[controller]))
    if any(AXES[a].estimator for a, _ in keys):
        if not all(AXES[a].estimator for a, _ in keys):
            raise ValueError("fly estimator axes and batch-simulator axes in separate runs")
        return fly_estimated_points(controller, policy, keys, n, window)
    p = load_params()
    plants = [BatchPlant.from_overrides(AXES[a].overrides(v), p, policy.limits) for a, v in keys]
    x0 = np.tile(hover_states(n, policy.adaptive), (len(keys), 1))
    t0 = time.perf_counter()
    m = fly(policy, x0, np.full(len(x0), window), np.ones(len(x0)), plant=BatchPlant.stack(plants, n),
            moment_lag=estimator_lag(len(x0)))
    wall = round((time.perf_counter() - t0) / len(keys), 2)
    out = []
    for i, (axis, value) in enumerate(keys):
        sl = slice(i * n, (i + 1) * n)
        ok, crashed = m.success[sl], m.crashed[sl]
        fine = ~crashed
        out.append({"controller": controller, "axis": axis, "value": value, "n": n, "window_s": window,
                    "success": float(np.mean(ok)), "crashes": int(crashed.sum()),
                    "arrival_median_s": float(np.nanmedian(m.arrival[sl][ok])) if ok.any() else None,
                    "energy_median": float(np.median(m.energy[sl][fine])) if fine.any() else None,
                    "final_error_median_m": float(np.median(m.final_pos_err[sl][fine])) if fine.any() else None,
                    "wall_s": wall})
    return out


def estimator_lag(batch: int):
    """The graph's moment estimator's lag as a model: its Butterworth low-pass (estimators.yaml:
    order, cutoff, rate) applied to the ideal (B, 3) moment, once per control tick. The estimator
    filters gyro, rotor speeds and velocity and differentiates the filtered rates; its I dOmega/dt
    term is exactly the filtered moment, the model moments (quadratic in rotor speed) nearly."""
    from state_estimator.moment_estimator import ButterworthLowPass, MomentEstimatorConfig

    c = MomentEstimatorConfig.load()
    lp = ButterworthLowPass(c.cutoff_hz, c.rate_hz, c.filter_order, 3 * batch)
    return lambda m: lp.step(np.ravel(m)).reshape(np.shape(m))


def hover_verdicts(t: np.ndarray, x: np.ndarray, crashed: np.ndarray, window: float = WINDOW) -> np.ndarray:
    """(K,) times [s], (K, B, 16) states relative to the target, (B,) crashed -> (B,) success as
    ``gcnet-eval`` judges a hover (inside 0.1 m, 0.1 m/s and 5 deg from before the end, and from
    window + HOLD_MARGIN at the latest, to the end)."""
    from gcnet_training.evaluate import ANG_TOL, HOLD_MARGIN, POS_TOL, VEL_TOL

    inside = ((np.linalg.norm(x[..., 0:3], axis=-1) < POS_TOL) & (np.linalg.norm(x[..., 3:6], axis=-1) < VEL_TOL)
              & (np.max(np.abs(x[..., 6:9]), axis=-1) < ANG_TOL))                  # (K, B)
    outside_t = np.where(inside, -np.inf, t[:, None])
    last_out = np.max(outside_t, axis=0)
    return ~crashed & (last_out < t[-1] - 1e-9) & (last_out <= window + HOLD_MARGIN)


def fly_estimated_points(controller: str, policy, keys: list[tuple[str, float]], n: int,
                         window: float = WINDOW) -> list[dict]:
    """Points of the axes that act through the estimator (``Axis.estimator``: mocap latency,
    sensor noise), flown in the graph's loop with the EKF and moment estimator
    (``estimated_loop``): n vehicles per point, each starting at rest, hovering, at the
    position and yaw of a near-region initial state (the EKF starts from rest, as in the graph)."""
    from gcnet_training.evaluate import CRASH_RULES, HOVER_TAIL
    from quad_model import hover_state, load_params

    from .estimated_loop import fly_estimated
    from .scenario import load_scenario

    p = load_params()
    starts = hover_states(n, policy.adaptive)
    x0 = np.array([hover_state(p, s[0:3], float(s[8])) for s in starts])
    raws = []
    for a, v in keys:
        raw = load_scenario("hover_point", {**AXES[a].overrides(v), "controller": {"model": HOVER_CONTROLLERS[controller]}}).raw
        raws += [raw] * n
    t0 = time.perf_counter()
    res = fly_estimated(policy, np.tile(x0, (len(keys), 1)), raws, window + HOVER_TAIL, CRASH_RULES, seed=SEED)
    wall = round((time.perf_counter() - t0) / len(keys), 2)
    ok = hover_verdicts(res.t, res.truth, res.crashed, window)
    final = np.linalg.norm(res.truth[-1, :, 0:3], axis=1)
    out = []
    for i, (axis, value) in enumerate(keys):
        sl = slice(i * n, (i + 1) * n)
        fine = ~res.crashed[sl]
        out.append({"controller": controller, "axis": axis, "value": value, "n": n, "window_s": window,
                    "loop": "estimated", "success": float(np.mean(ok[sl])), "crashes": int(res.crashed[sl].sum()),
                    "arrival_median_s": None,
                    "energy_median": float(np.median(res.energy[sl][fine])) if fine.any() else None,
                    "final_error_median_m": float(np.median(final[sl][fine])) if fine.any() else None,
                    "wall_s": wall})
    return out


def track_start_states(seeds: int, p) -> np.ndarray:
    """(seeds, 16) hover states at the track's first corner (seed 0 exactly there, the others
    within DFBC_START_SPREAD of it), heading 0 as the graph's track flights start."""
    from quad_model import hover_state

    start = np.asarray(_track().waypoints[0], dtype=float)
    offsets = np.random.default_rng(SEED).uniform(-DFBC_START_SPREAD, DFBC_START_SPREAD, (seeds, 3))
    offsets[0] = 0.0
    return np.array([hover_state(p, start + o, 0.0) for o in offsets])


def fly_track_points(controller: str, keys: list[tuple[str, float]], seeds: int) -> list[dict]:
    """The adaptive waypoint G&CNet on the track (gates switched within the tracker's radius, as
    the graph's track_gcnet flies it) for TRACK_LAPS laps within TRACK_DURATION, ``seeds`` start
    positions per point, at the graph's 500 Hz, with the moment an ideal estimator measures
    (``BatchPlant.unmodeled_moment``); success: the laps flown without a crash. Lap time: when
    the tracker counts the last lap (within its radius of the first corner)."""
    from gcnet_controller.models import model_path
    from gcnet_controller.policy import GcnetPolicy
    from gcnet_controller.targets import TargetTracker
    from gcnet_training.evaluate import GRAPH_PERIOD
    from quad_model import BatchSimulator, Disturbance, load_params
    from quad_model.crash import CrashRules

    from .scenario import load_scenario, track_corners

    policy = GcnetPolicy.load(model_path(TRACK_CONTROLLERS[controller]))
    p = load_params()
    plants = [BatchPlant.from_overrides(AXES[a].overrides(v), p, policy.limits) for a, v in keys]
    st = BatchPlant.stack(plants, seeds)
    B = len(keys) * seeds
    x0 = np.tile(track_start_states(seeds, p), (len(keys), 1))
    corners = np.array(track_corners())
    trackers = [TargetTracker(corners, "gates") for _ in range(B)]
    path = st.command_path(B)
    lap_t = np.full(B, np.nan)
    energy = np.zeros(B)
    lag = estimator_lag(B)

    def control(t: float, x: np.ndarray) -> np.ndarray:
        inp = np.empty((B, 16))
        for b, tr in enumerate(trackers):
            if tr.update(t, x[b]).lap == TRACK_LAPS and np.isnan(lap_t[b]):
                lap_t[b] = t
            inp[b] = tr.network_input(x[b])
        m = lag(st.unmodeled_moment(p, x))
        u = np.asarray(policy(np.hstack([inp, m]) if policy.adaptive else inp), dtype=float)
        energy[:] += np.where(np.isnan(lap_t), np.sum(u * u, axis=1) * GRAPH_PERIOD, 0.0)
        return path(u)

    crash = load_scenario("track_gcnet").raw["crash"]
    sim = BatchSimulator(st.params, policy.limits, dt=1e-3,
                         crash_rules=CrashRules(ground_z=crash["ground_z"], arena_half_size=crash["arena_half_size"]))
    dist = Disturbance(moment=st.moment if np.any(st.moment) else None, force_scale=st.force_scale)
    t0 = time.perf_counter()
    res = sim.run(x0, control, TRACK_DURATION, control_period=GRAPH_PERIOD, disturbance=dist, record_every=50)
    wall = round((time.perf_counter() - t0) / len(keys), 2)
    crashed = res.crashed & ~(res.crash_time > lap_t)      # a crash after the last lap does not count
    ok = ~crashed & ~np.isnan(lap_t)
    out = []
    for i, (axis, value) in enumerate(keys):
        sl = slice(i * seeds, (i + 1) * seeds)
        out.append({"controller": controller, "axis": axis, "value": value, "n": seeds, "laps": TRACK_LAPS,
                    "success": float(np.mean(ok[sl])), "crashes": int(crashed[sl].sum()),
                    "arrival_median_s": float(np.median(lap_t[sl][ok[sl]])) if ok[sl].any() else None,
                    "energy_median": float(np.median(energy[sl][ok[sl]])) if ok[sl].any() else None,
                    "final_error_median_m": None, "wall_s": wall})
    return out


def _dfbc_flights(plants: list[BatchPlant], alphas: list[float], x0: np.ndarray) -> tuple:
    """Vehicle b: the DFBC at alphas[b] on the track in plant b from x0[b] (perfect sensing),
    flown until the slowest vehicle's last planned lap (dfbc.yaml's laps_flown) -> (result,
    planned (B,) end times [s], stacked plant, sweep spec). Each vehicle is judged only to its
    own planned end."""
    from dfbc_indi.controller import ROTOR_LIMITS, BatchPolicy, DfbcController, DfbcSetup
    from dfbc_indi.sweep import SweepSpec
    from quad_model import BatchSimulator, Disturbance, load_params

    setup = DfbcSetup.load()
    spec = SweepSpec.from_mapping(setup.raw.get("sweep"))
    traj = _track()
    p = load_params()
    lim = p.limits(ROTOR_LIMITS)
    st = BatchPlant.stack(plants, 1)
    B = len(plants)
    ctrls = [DfbcController(traj, p, lim, setup.gains, a, t0=0.0) for a in alphas]
    inner = BatchPolicy(ctrls, [st.vehicle(b) for b in range(B)], st.force_scale)
    path = st.command_path(B)
    planned = np.array([traj.lap_times(a)[spec.laps_flown - 1] for a in alphas])
    sim = BatchSimulator(st.params, lim, dt=spec.sim_dt)
    dist = Disturbance(moment=st.moment, force_scale=st.force_scale)
    res = sim.run(x0, lambda t, x: path(inner(t, x)), float(planned.max()), control_period=spec.control_period,
                  disturbance=dist, record_every=2)
    return res, planned, st, spec


def _track():
    from dfbc_indi.controller import DfbcSetup
    from dfbc_indi.min_snap import plan_track

    setup = DfbcSetup.load()
    return plan_track(setup.track, setup.planner)


def _dfbc_judge(res, planned: np.ndarray, alphas: list[float], u_max, spec) -> dict:
    """Per vehicle of ``_dfbc_flights``, up to its planned end: crashed (and when, why),
    lost track (max error > lost_track_error), energy, max error, and rotor saturation (commands
    at the upper limit u_max: the fraction of ticks per rotor and the longest unbroken stretch
    [s])."""
    traj = _track()
    t = res.t
    B = len(alphas)
    ref = np.stack([traj.sample(t, a).pos for a in alphas], axis=1)               # (K, B, 3)
    err = np.linalg.norm(res.x[:, :, 0:3] - ref, axis=2)                          # (K, B)
    crashed = res.crashed & (res.crash_time <= planned + 1e-9)
    end = np.where(crashed, res.crash_time, planned)
    flown = t[:, None] <= end[None, :]
    max_err = np.where(flown, err, 0.0).max(axis=0)
    dt = np.diff(t, append=t[-1])[:, None]
    energy = np.sum(np.where(flown, np.sum(res.u ** 2, axis=2) * dt, 0.0), axis=0)
    at_top = (res.u >= np.reshape(u_max, (1, -1, 1)) - 1e-3) & flown[:, :, None]   # (K, B, 4)
    sat_any = ((res.u <= 1e-3) | at_top) & flown[:, :, None]
    frac = at_top.sum(axis=0) / np.maximum(flown.sum(axis=0), 1)[:, None]          # (B, 4)
    longest = np.zeros((B, 4))
    for b in range(B):
        for r in range(4):
            longest[b, r] = _longest_run(at_top[:, b, r]) * float(np.median(np.diff(t)))
    lost = ~crashed & (max_err > spec.lost_track_error)
    return {"crashed": crashed, "crash_time": np.where(crashed, res.crash_time, np.nan),
            "crash_reason": np.where(crashed, res.crash_reason, ""), "lost": lost, "ok": ~crashed & ~lost,
            "max_err": max_err, "energy": energy, "top_fraction": frac, "top_longest_s": longest,
            "saturated_fraction": sat_any.any(axis=2).sum(axis=0) / np.maximum(flown.sum(axis=0), 1)}


def _longest_run(flags: np.ndarray) -> int:
    """Length of the longest stretch of True in a 1-D bool array."""
    if not flags.any():
        return 0
    edges = np.flatnonzero(np.diff(np.concatenate([[0], flags.astype(np.int8), [0]])))
    return int((edges[1::2] - edges[0::2]).max())


def fly_dfbc_points(controller: str, keys: list[tuple[str, float]], seeds: int) -> list[dict]:
    """The DFBC on the track (dfbc.yaml's laps_flown laps at the controller's alpha), perfect
    sensing, ``seeds`` start positions per point (seed 0 at the first corner, the others within
    DFBC_START_SPREAD of it); success: flown to the end without a crash and never farther than
    dfbc.yaml's lost_track_error from the reference."""
    from dfbc_indi.controller import ROTOR_LIMITS
    from quad_model import hover_state, load_params

    alpha = DFBC_CONTROLLERS[controller]
    traj = _track()
    p = load_params()
    lim = p.limits(ROTOR_LIMITS)
    plants = [BatchPlant.from_overrides(AXES[a].overrides(v), p, lim) for a, v in keys for _ in range(seeds)]
    B = len(plants)
    rng = np.random.default_rng(SEED)
    start = np.asarray(traj.waypoints[0], dtype=float)
    offsets = rng.uniform(-DFBC_START_SPREAD, DFBC_START_SPREAD, (seeds, 3))
    offsets[0] = 0.0
    x0 = np.array([hover_state(p, start + offsets[b % seeds], float(traj.yaws[0])) for b in range(B)])
    t0 = time.perf_counter()
    res, planned, st, spec = _dfbc_flights(plants, [alpha] * B, x0)
    wall = round((time.perf_counter() - t0) / len(keys), 2)
    j = _dfbc_judge(res, planned, [alpha] * B, st.u_max, spec)
    out = []
    for i, (axis, value) in enumerate(keys):
        sl = slice(i * seeds, (i + 1) * seeds)
        fine = ~j["crashed"][sl]
        per_rotor = j["top_fraction"][sl].mean(axis=0)
        out.append({"controller": controller, "axis": axis, "value": value, "n": seeds, "alpha": alpha,
                    "success": float(np.mean(j["ok"][sl])), "crashes": int(j["crashed"][sl].sum()),
                    "arrival_median_s": float(planned[0]) if j["ok"][sl].any() else None,
                    "energy_median": float(np.median(j["energy"][sl][fine])) if fine.any() else None,
                    "final_error_median_m": float(np.median(j["max_err"][sl][fine])) if fine.any() else None,
                    "saturated_fraction": float(np.mean(j["saturated_fraction"][sl])),
                    "most_saturated_rotor": int(np.argmax(per_rotor)) + 1,
                    "most_saturated_rotor_fraction": float(per_rotor.max()), "wall_s": wall})
    return out


def side_weight() -> dict:
    """The side weight's scenario overrides, as the graph's robustness experiment flies them
    (config/experiments.yaml: experiments.robustness.flights.dfbc.set)."""
    from .experiments import load_experiments

    return load_experiments()["robustness"]["flights"]["dfbc"]["set"]


def with_side_weight(axis: str, value: float) -> dict:
    """The overrides of gap (axis, value) on top of the side weight: the weight's moment and
    mass, plus the gap (an added-mass gap adds to the weight's mass)."""
    import copy

    from .scenario import _deep_merge

    weight = copy.deepcopy(side_weight())
    gap = AXES[axis].overrides(value)
    if axis == "mass":
        weight["disturbances"]["side_weight"]["mass"] += gap["disturbances"]["side_weight"]["mass"]
        return weight
    return _deep_merge(weight, gap)


def fly_weight_points(keys: list[tuple[str, float]], alphas: list[float]) -> list[dict]:
    """The fifth claim's search: the DFBC with the side weight plus gap (axis, value), flown at
    every alpha (one batch: keys x alphas vehicles, perfect sensing, from the first corner) ->
    per point the outcome of each alpha, the largest alpha that finishes, the first that fails
    and how, and its rotors' saturation at the upper limit (which rotor, for how long)."""
    from dfbc_indi.controller import ROTOR_LIMITS
    from quad_model import hover_state, load_params

    traj = _track()
    p = load_params()
    lim = p.limits(ROTOR_LIMITS)
    plants = [BatchPlant.from_overrides(with_side_weight(a, v), p, lim) for a, v in keys for _ in alphas]
    every = [float(al) for _ in keys for al in alphas]
    x0 = np.tile(hover_state(p, traj.waypoints[0], float(traj.yaws[0])), (len(plants), 1))
    t0 = time.perf_counter()
    res, planned, st, spec = _dfbc_flights(plants, every, x0)
    wall = round((time.perf_counter() - t0) / len(keys), 2)
    j = _dfbc_judge(res, planned, every, st.u_max, spec)
    out = []
    for i, (axis, value) in enumerate(keys):
        flights = []
        for k, al in enumerate(alphas):
            b = i * len(alphas) + k
            rotor = int(np.argmax(j["top_longest_s"][b]))
            flights.append({"alpha": float(al), "outcome": "finished" if j["ok"][b] else (
                                f"crash ({j['crash_reason'][b]})" if j["crashed"][b] else "lost track"),
                            "crash_time_s": None if not j["crashed"][b] else float(j["crash_time"][b]),
                            "lap4_s": float(planned[b]), "energy": float(j["energy"][b]),
                            "max_error_m": float(j["max_err"][b]),
                            "saturated_fraction": float(j["saturated_fraction"][b]),
                            "rotor_at_limit_fraction": [float(f) for f in j["top_fraction"][b]],
                            "longest_at_limit_rotor": rotor + 1,
                            "longest_at_limit_s": float(j["top_longest_s"][b, rotor])})
        finished = [f["alpha"] for f in flights if f["outcome"] == "finished"]
        failed = next((f for f in flights if f["outcome"] != "finished"), None)
        out.append({"controller": WEIGHT_CONTROLLER, "axis": axis, "value": value, "n": len(alphas),
                    "success": len(finished) / len(alphas),
                    "largest_finished_alpha": max(finished) if finished else None,
                    "first_failed_alpha": None if failed is None else failed["alpha"],
                    "first_failure": None if failed is None else failed["outcome"],
                    "flights": flights, "wall_s": wall,
                    "verdict": (f"finishes to alpha {max(finished) if finished else '-'}; " +
                                ("no failure" if failed is None else
                                 f"{failed['outcome']} at {failed['alpha']:g}, rotor {failed['longest_at_limit_rotor']} "
                                 f"at its limit for {failed['longest_at_limit_s']:.2f} s"))})
    return out


#: how closely a graph spot check's figures must follow its batch point (the graph flies with
#: sensor noise and the EKF, the batch simulator on the true state)
SPOT_TOLERANCE = {"final_error_m": (0.05, 0.10), "lap_s": (0.2, 0.0), "energy": (0.0, 0.05)}


def _close(key: str, a: float | None, b: float | None) -> bool:
    """a and b agree within SPOT_TOLERANCE[key]: (absolute, relative to b); None agrees with None."""
    if a is None or b is None:
        return a is None and b is None
    absolute, relative = SPOT_TOLERANCE[key]
    return abs(a - b) <= max(absolute, relative * abs(b))


def spot_check(controller: str, axis: str, value: float, out: Path) -> dict:
    """One point of a map flown through the ROS 2 graph (the same gap as scenario overrides,
    default sensor noise, one process per arrangement default) and in the batch simulator (or
    the estimator loop) from the graph's start -> both verdicts and figures, and whether they
    agree (``spot_agree``)."""
    if controller in HOVER_CONTROLLERS:
        r = _spot_hover(controller, axis, value, out)
    elif controller in TRACK_CONTROLLERS or controller in DFBC_CONTROLLERS:
        r = _spot_track(controller, axis, value, out)
    else:
        raise ValueError(f"no spot checks for {controller!r}; known: {list(CONTROLLERS)}")
    r["agree"], r["compared"] = spot_agree(r)
    return r


def spot_agree(r: dict) -> tuple[bool, list[str]]:
    """A spot check's verdict: the batch and graph flights agree on success and crash, and, when
    they succeed, on their figures (within SPOT_TOLERANCE; a failed flight's figures depend on how
    it failed) -> (agree, the figures compared)."""
    b, g = r["batch"], r["graph"]
    figures = [k for k in SPOT_TOLERANCE if k in b and b["success"] and g["success"]]
    return (bool(b["success"] == g["success"] and b["crashed"] == g["crashed"]
                 and all(_close(k, g[k], b[k]) for k in figures)), figures)


def _fresh(out: Path, name: str) -> str:
    """A spot check's run name, its bag and run folder from an interrupted attempt removed."""
    import shutil

    for d in (out / name, out / f"{name}.run"):
        shutil.rmtree(d, ignore_errors=True)
    return name


def _spot_hover(controller: str, axis: str, value: float, out: Path) -> dict:
    """Hover: the graph's hover_point against the batch simulator (or, for an estimator axis, the
    estimator loop) from the same state; judged as the sweep."""
    from flight_analysis.bag_reader import read_flight
    from gcnet_controller.models import model_path
    from gcnet_controller.policy import GcnetPolicy
    from gcnet_training.evaluate import CRASH_RULES, HOVER_TAIL, fly
    from quad_model import hover_state, load_params

    from .estimated_loop import fly_estimated
    from .launcher import run_scenario
    from .scenario import load_scenario

    a = AXES[axis]
    model = HOVER_CONTROLLERS[controller]
    policy = GcnetPolicy.load(model_path(model))
    p = load_params()
    duration = WINDOW + HOVER_TAIL
    # at rest at the position and yaw of the maps' first initial state: a flight that must reach
    # the target (one that starts on it passes even if the controller never commands)
    first = hover_states(1, policy.adaptive)[0]
    x0 = hover_state(p, first[0:3], float(first[8]))[None]
    target = load_scenario("hover_point").controller["targets"][0]
    s = load_scenario("hover_point", {**a.overrides(value), "duration": duration, "controller": {"model": model},
                                      "start": {"position": [float(t + d) for t, d in zip(target, first[0:3])],
                                                "yaw": float(first[8])}})
    if a.estimator:
        res = fly_estimated(policy, x0, [s.raw], duration, CRASH_RULES, seed=SEED)
        batch = {"success": bool(hover_verdicts(res.t, res.truth, res.crashed)[0]), "crashed": bool(res.crashed[0]),
                 "final_error_m": float(np.linalg.norm(res.truth[-1, 0, 0:3]))}
    else:
        plant = BatchPlant.from_overrides(a.overrides(value), p, policy.limits)
        m = fly(policy, x0, np.full(1, WINDOW), np.ones(1), plant=plant, moment_lag=estimator_lag(1))
        batch = {"success": bool(m.success[0]), "crashed": bool(m.crashed[0]), "final_error_m": float(m.final_pos_err[0])}
    run = run_scenario(s, out, _fresh(out, f"{controller}_{axis}_{value:g}"), progress=False)
    fl = read_flight(run.bag, only={"truth"})
    target = np.array(s.controller["targets"][0])
    x = fl.truth.v[:, None, :].copy()
    x[:, 0, 0:3] -= target
    crashed = np.array([bool(run.summary["crashed"])])
    graph = {"success": bool(hover_verdicts(fl.truth.t, x, crashed)[0]), "crashed": bool(crashed[0]),
             "final_error_m": float(np.linalg.norm(x[-1, 0, 0:3])), "bag": str(run.bag)}
    return {"controller": controller, "axis": axis, "value": value, "batch": batch, "graph": graph}


def _spot_track(controller: str, axis: str, value: float, out: Path) -> dict:
    """Track: the graph's track_gcnet / track_dfbc with the gap against the batch point's seed 0
    (the same start). G&CNet: success = 4 laps without a crash, lap time = the controller's lap
    event; DFBC: no crash and never lost_track_error off its reference, lap time = the plan's."""
    from dfbc_indi.sweep import SweepSpec
    from dfbc_indi.controller import DfbcSetup
    from flight_analysis.bag_reader import read_flight
    from flight_analysis.metrics import energy_curve
    from flight_analysis.summary import normalized_commands

    from .launcher import run_scenario
    from .scenario import load_scenario

    over = AXES[axis].overrides(value)
    if controller in TRACK_CONTROLLERS:
        b = fly_track_points(controller, [(axis, value)], 1)[0]
        s = load_scenario("track_gcnet", {**over, "duration": TRACK_DURATION,
                                          "controller": {"model": TRACK_CONTROLLERS[controller]}})
    else:
        b = fly_dfbc_points(controller, [(axis, value)], 1)[0]
        s = load_scenario("track_dfbc", {**over, "controller": {"params": {"alpha": DFBC_CONTROLLERS[controller]}}})
    batch = {"success": b["success"] == 1.0, "crashed": b["crashes"] > 0, "lap_s": b["arrival_median_s"],
             "energy": b["energy_median"] if b["success"] == 1.0 else None}
    run = run_scenario(s, out, _fresh(out, f"{controller}_{axis}_{value:g}"), progress=False)
    fl = read_flight(run.bag, only={"truth", "cmd"})
    crashed = bool(run.summary["crashed"])
    u, t = normalized_commands(fl), fl.cmd.t
    e = energy_curve(t, u)
    if controller in TRACK_CONTROLLERS:
        lap = next((ev["t"] for ev in fl.events if ev.get("event") == "target" and ev.get("lap") == TRACK_LAPS), None)
        ok = lap is not None and not crashed
    else:
        traj, alpha = _track(), DFBC_CONTROLLERS[controller]
        spec = SweepSpec.from_mapping(DfbcSetup.load().raw.get("sweep"))
        lap = float(traj.lap_times(alpha)[spec.laps_flown - 1])
        m = fl.truth.t <= lap
        err = np.linalg.norm(fl.truth.v[m, 0:3] - traj.sample(fl.truth.t[m], alpha).pos, axis=1)
        ok = not crashed and float(err.max()) <= spec.lost_track_error
    graph = {"success": bool(ok), "crashed": crashed, "lap_s": float(lap) if ok else None,
             "energy": float(np.interp(lap, t, e)) if ok else None, "bag": str(run.bag)}
    return {"controller": controller, "axis": axis, "value": value, "batch": batch, "graph": graph}


def spot_points(points: list[dict], controller: str, axis: str) -> list[tuple[str, float]]:
    """The graph spot checks of one map: (role, value) for a safe point (the nominal), one near
    the edge (the end of the tolerated range farther from the nominal) and one past it (the
    first value beyond that end; or beyond the other end when the range reaches the sweep's
    end on this side). A map with no failing value has no point past the edge."""
    vals = sorted(p["value"] for p in points if p["controller"] == controller and p["axis"] == axis)
    r = tolerated(points, controller, axis)
    nominal = AXES[axis].nominal
    if not vals or r is None:
        return [("safe", nominal)] if nominal in vals else []
    lo, hi = r
    out = [("safe", nominal)]
    ends = sorted([(lo, -1), (hi, +1)], key=lambda e: -abs(e[0] - nominal))
    edge = next((e for e in ends if e[0] != nominal), None)
    if edge is not None:
        out.append(("edge", edge[0]))
    for end, side in ends:
        beyond = [v for v in vals if (v - end) * side > 0]
        if beyond:
            out.append(("past", min(beyond, key=lambda v: abs(v - end))))
            break
    return out


def spot_path(out: Path, controller: str, axis: str, value: float) -> Path:
    return out / "spot" / controller / axis / f"{value:g}.json"


def spot_sweep(out: Path, controllers: list[str], axes: list[str], progress=print) -> list[dict]:
    """Fly the spot checks (``spot_points``) of every map of the points under ``out`` that is not
    on disk yet -> all spot checks of those maps (resumable as the sweep)."""
    points = load_points(out)
    todo = [(c, a, role, v) for c in controllers for a in axes for role, v in spot_points(points, c, a)]
    done = []
    t0 = time.monotonic()
    for i, (c, a, role, v) in enumerate(todo):
        path = spot_path(out, c, a, v)
        if path.is_file():
            r = json.loads(path.read_text())
        else:
            r = spot_check(c, a, v, out / "spot_bags")
            r["role"] = role
            path.parent.mkdir(parents=True, exist_ok=True)
            path.with_suffix(".tmp").write_text(json.dumps(r, indent=1))
            path.with_suffix(".tmp").replace(path)
        done.append(r)
        progress(f"[{i + 1}/{len(todo)}] spot {c:15s} {AXES[a].describe(v):32s} {role:4s}  batch "
                 f"{'ok' if r['batch']['success'] else 'FAIL'}  graph {'ok' if r['graph']['success'] else 'FAIL'}  "
                 f"{'agree' if spot_agree(r)[0] else 'DISAGREE'}  ({time.monotonic() - t0:.0f} s in all)")
    return done


def load_spots(out: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted((out / "spot").glob("*/*/*.json"))]


def point_path(out: Path, controller: str, axis: str, value: float) -> Path:
    return out / controller / axis / f"{value:g}.json"


def _save(out: Path, r: dict) -> None:
    path = point_path(out, r["controller"], r["axis"], r["value"])
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(r, indent=1))
    tmp.replace(path)   # a point is on disk whole or not at all


def sweep(out: Path, controllers: list[str], axes: list[str], n: int, jobs: int = 1, progress=print,
          values: dict[str, list[float]] | None = None, window: float = WINDOW, chunk: int = 16,
          seeds: int = 10, scheduler=None) -> list[dict]:
    """Fly every point not on disk yet (or flown with another n), ``chunk`` points of a controller
    per batch run and ``jobs`` runs at a time (processes); -> every point's figures. n: initial
    states per hover point; seeds: start positions per DFBC point. ``values``: axis -> the values
    to fly (default: the axis's own). ``scheduler``: a Dask scheduler address (or
    distributed.Client) to fly the batch runs on that cluster instead of local processes; the
    points are the same either way (each run is deterministic)."""
    import concurrent.futures as cf
    import multiprocessing as mp

    count = {c: seeds if c in DFBC_CONTROLLERS or c in TRACK_CONTROLLERS else len(WEIGHT_ALPHAS) if c == WEIGHT_CONTROLLER else n
             for c in controllers}

    def axis_values(c: str, a: str):
        if c == WEIGHT_CONTROLLER:
            return (values or {}).get(a, WEIGHT_GAPS.get(a, ()))
        if c not in HOVER_CONTROLLERS and AXES[a].estimator:
            return ()   # the DFBC's maps fly with perfect sensing only (see the module's docstring)
        return (values or {}).get(a, AXES[a].values)

    todo = [(c, a, v) for c in controllers for a in axes for v in axis_values(c, a)]
    have = {}
    for k in todo:
        if point_path(out, *k).is_file():
            r = json.loads(point_path(out, *k).read_text())
            if r.get("n") == count[k[0]]:
                have[k] = r
    runs = []
    for c in controllers:
        for est in (False, True):
            left = [(a, v) for cc, a, v in todo if cc == c and (cc, a, v) not in have and AXES[a].estimator == est]
            # a weight point is already 22 flights; estimator-loop vehicles cost ~100x batch ones
            size = 1 if c == WEIGHT_CONTROLLER else min(chunk, 2) if est else chunk
            runs += [(c, left[i:i + size]) for i in range(0, len(left), size)]
    n_left = sum(len(keys) for _, keys in runs)
    t0 = time.monotonic()
    flown = 0

    def land(results: list[dict]) -> None:
        nonlocal flown
        for r in results:
            have[(r["controller"], r["axis"], r["value"])] = r
            _save(out, r)
            flown += 1
            verdict = r.get("verdict") or f"success {100 * r['success']:5.1f}%  crashes {r['crashes']:3d}"
            progress(f"[{flown}/{n_left}] {r['controller']:15s} {AXES[r['axis']].describe(r['value']):32s} "
                     f"{verdict}  ({time.monotonic() - t0:.0f} s in all)")

    if have:
        progress(f"{len(have)} of {len(todo)} points recorded earlier")
    if scheduler is not None and runs:
        from distributed import Client, as_completed

        client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
        try:
            futs = [client.submit(fly_points, c, keys, count[c], window, pure=False) for c, keys in runs]
            for fut in as_completed(futs):
                land(fut.result())
                fut.release()
        finally:
            if client is not scheduler:
                client.close()
    elif jobs <= 1 or len(runs) <= 1:
        for c, keys in runs:
            land(fly_points(c, keys, count[c], window))
    else:
        with cf.ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn")) as pool:
            futs = [pool.submit(fly_points, c, keys, count[c], window) for c, keys in runs]
            for fut in cf.as_completed(futs):
                land(fut.result())
    return [have[k] for k in todo]


def load_points(out: Path) -> list[dict]:
    """Every point under ``out`` (<controller>/<axis>/<value>.json; spot checks and their bags
    live beside them)."""
    return [json.loads(p.read_text()) for c in (*CONTROLLERS, WEIGHT_CONTROLLER)
            for p in sorted((out / c).glob("*/*.json"))]


def tolerated(points: list[dict], controller: str, axis: str, threshold: float = 0.9) -> tuple[float, float] | None:
    """The contiguous range of values around the nominal where success >= threshold."""
    a = AXES[axis]
    by_v = {p["value"]: p["success"] for p in points if p["controller"] == controller and p["axis"] == axis}
    vals = sorted(by_v)
    if a.nominal not in by_v or by_v[a.nominal] < threshold:
        return None
    i = vals.index(a.nominal)
    lo = hi = i
    while lo > 0 and by_v[vals[lo - 1]] >= threshold:
        lo -= 1
    while hi < len(vals) - 1 and by_v[vals[hi + 1]] >= threshold:
        hi += 1
    return vals[lo], vals[hi]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="flight-robustness", description=__doc__.splitlines()[0])
    ap.add_argument("action", choices=["sweep", "spot", "report", "axes"])
    ap.add_argument("--controllers", default=",".join(CONTROLLERS))
    ap.add_argument("--axes", default=",".join(AXES))
    ap.add_argument("--n", type=int, default=50, help="initial states per hover point")
    ap.add_argument("--seeds", type=int, default=10, help="start positions per DFBC point (its flights are "
                                                           "deterministic: 1 gives the map, more its spread)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="batch runs at once (processes)")
    ap.add_argument("--chunk", type=int, default=16, help="points per batch run")
    ap.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:8786); default: local processes")
    ap.add_argument("--out", default="out/robustness", help="where the points go")
    ap.add_argument("--reports", default="out/reports", help="where the report goes (committed: reports)")
    args = ap.parse_args(argv)
    if args.action == "axes":
        for a in AXES.values():
            print(f"{a.name:12s} {a.label} [{a.unit}]: {', '.join(f'{v:g}' for v in a.values)}")
        return 0
    controllers = [c for c in args.controllers.split(",") if c]
    axes = [a for a in args.axes.split(",") if a]
    bad = [c for c in controllers if c not in (*CONTROLLERS, WEIGHT_CONTROLLER)] + [a for a in axes if a not in AXES]
    if bad:
        print(f"flight-robustness: unknown controller(s) or axis(es) {bad}; controllers: {list(CONTROLLERS)}, "
              f"axes: {list(AXES)}", file=sys.stderr)
        return 2
    if args.n < 1 or args.seeds < 1:
        print(f"flight-robustness: --n and --seeds must be >= 1, got {args.n} and {args.seeds}", file=sys.stderr)
        return 2
    out = Path(args.out)
    try:
        if args.action == "sweep":
            t0 = time.monotonic()
            sweep(out, controllers, axes, args.n, max(1, args.jobs), chunk=max(1, args.chunk), seeds=args.seeds,
                  scheduler=args.scheduler)
            print(f"swept in {time.monotonic() - t0:.0f} s wall")
        if args.action == "spot":
            t0 = time.monotonic()
            spot_sweep(out, [c for c in controllers if c != WEIGHT_CONTROLLER], axes)
            print(f"spot checks flown in {time.monotonic() - t0:.0f} s wall")
        from flight_analysis.robustness_report import write_report

        path = write_report(load_points(out), Path(args.reports), load_spots(out))
    except KeyboardInterrupt:
        print("flight-robustness: interrupted; finished points are kept, run the same command to go on",
              file=sys.stderr)
        return 130
    print(f"report: {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
