"""The flights of the robustness maps (``flight-robustness``): one function per kind of
controller flies many points of its maps in one run and returns their figures (JSON-ready).
What each controller flies and how it is judged: ``flight_campaigns.robustness``.

The batch flights fly the compiled batch simulator where it can be built
(``quad_model.batch_kernel``, the numpy loop's results), else numpy; FLIGHT_BATCH_SIM
(numpy, compiled, auto) chooses, in the sweep's worker processes too (``simulator``).

Pure (no rclpy).
"""
from __future__ import annotations

import functools
import os
import time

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
#: how a flight of a map ends (verdicts.yaml: maps): a failure is the first class that fits
OUTCOMES = ("success", "crash", "saturation", "offset", "no_reach")


def simulator() -> str:
    """The batch simulator's backend for these flights: FLIGHT_BATCH_SIM, default auto."""
    return os.environ.get("FLIGHT_BATCH_SIM", "auto")


def point_rng(seed_set: int, axis: str, value: float) -> np.random.Generator:
    """The draws of one map point in one seed set: a generator of its own, seeded from (SEED,
    seed set, axis, value), so that every point and every seed set gets fresh, independent
    draws, and the controllers of a kind the same ones at a point (paired comparisons)."""
    import zlib

    key = zlib.crc32(f"{axis}={float(value):g}".encode())
    return np.random.default_rng(np.random.SeedSequence([SEED, int(seed_set), key]))


def hover_states(n: int, adaptive: bool, seed: int = SEED, rng: np.random.Generator | None = None) -> np.ndarray:
    """(n, 16) initial states from the near region of the hover box, drawn with ``rng`` (default:
    a generator seeded with ``seed``)."""
    from gcnet_training.scenarios import load_ocp_scenario

    sc = load_ocp_scenario("hover_adaptive" if adaptive else "hover_nominal", region="near")
    return sc.sample_uniform(np.random.default_rng(seed) if rng is None else rng, n)[:, :16]


def point_starts(keys: list[tuple[str, float]], n: int, seed_set: int, draw) -> np.ndarray:
    """(len(keys) * n, 16): each point's n starts, ``draw(n, rng)`` with the point's own
    generator (``point_rng``)."""
    return np.concatenate([draw(n, point_rng(seed_set, a, v)) for a, v in keys])


def outcomes(success: np.ndarray, crashed: np.ndarray, at_limit: np.ndarray | None = None,
             offset: np.ndarray | None = None) -> dict[str, int]:
    """(B,) per flight: success, crashed, the share of its control ticks with a rotor command at
    the plant's reachable limit (None: not measured), steadily off the target (hover; None: not
    a hover) -> the count of each of OUTCOMES (verdicts.yaml: maps; a failure is the first
    class that fits: crash, saturation, offset, no_reach)."""
    from .verdicts import verdicts

    rule = verdicts().maps
    B = len(success)
    sat = np.zeros(B, bool) if at_limit is None else np.asarray(at_limit) >= rule.saturation_fraction
    off = np.zeros(B, bool) if offset is None else np.asarray(offset, bool)
    cls = np.where(success, 0, np.where(crashed, 1, np.where(sat, 2, np.where(off, 3, 4))))
    return {name: int(np.sum(cls == i)) for i, name in enumerate(OUTCOMES)}


def steady_offset(final_error: np.ndarray, final_speed: np.ndarray) -> np.ndarray:
    """(B,) hover flights that end still (under maps.settled_speed_m_s) within maps.offset_max_m of
    the target: a failure of these is a steady offset, not a loss of control."""
    from .verdicts import verdicts

    rule = verdicts().maps
    return (np.asarray(final_error) < rule.offset_max_m) & (np.asarray(final_speed) < rule.settled_speed_m_s)


class _Recorder:
    """A policy as ``gcnet_training.evaluate.fly_policy`` calls it (every attribute the policy's), which
    also records, per vehicle, how many control ticks a rotor command reached the plant's
    reachable limit u_max (a command at or above it is flown as u_max), and the last input's
    position and velocity (one control period before the end)."""

    def __init__(self, policy, u_max, batch: int):
        self.__dict__.update(policy=policy, u_max=np.reshape(np.asarray(u_max, float), (-1, 1)),
                             top=np.zeros(batch), ticks=0, last=np.zeros((batch, 6)))

    def __getattr__(self, name):
        return getattr(self.__dict__["policy"], name)

    def __call__(self, inp):
        u = np.asarray(self.policy(inp), dtype=float)
        self.top += np.any(u >= self.u_max - 1e-3, axis=1)
        self.ticks += 1
        self.last = np.array(inp, dtype=float)[:, :6]
        return u

    def at_limit(self) -> np.ndarray:
        return self.top / max(self.ticks, 1)


def fly_points(controller: str, keys: list[tuple[str, float]], n: int, window: float = WINDOW,
               seed_set: int = 0) -> list[dict]:
    """Points (axis, value) of one controller's maps, flown together in one batch (each point's
    n vehicles with its own plant: ``BatchPlant.stack``, and its own draws of seed set
    ``seed_set``: ``point_rng``) -> their figures (JSON-ready): success fraction, k successes
    of n, the outcome of each flight counted (``outcomes``). A hover flight lasts window + 4 s;
    the batch simulator's cost is mostly per step, so stacking points is what makes a map cheap."""
    from gcnet_controller.models import model_path
    from gcnet_controller.policy import GcnetPolicy
    from gcnet_training.evaluate import fly_policy
    from quad_model import load_params

    if controller in DFBC_CONTROLLERS:
        return fly_dfbc_points(controller, keys, n, seed_set)
    if controller == WEIGHT_CONTROLLER:
        return fly_weight_points(keys, list(WEIGHT_ALPHAS), seed_set)
    if controller in TRACK_CONTROLLERS:
        return fly_track_points(controller, keys, n, seed_set)
    if controller not in HOVER_CONTROLLERS:
        raise ValueError(f"unknown controller {controller!r}; known: {list(CONTROLLERS)}")
    policy = GcnetPolicy.load(model_path(HOVER_CONTROLLERS[controller]))
    if any(AXES[a].estimator for a, _ in keys):
        if not all(AXES[a].estimator for a, _ in keys):
            raise ValueError("fly estimator axes and batch-simulator axes in separate runs")
        return fly_estimated_points(controller, policy, keys, n, window, seed_set)
    p = load_params()
    plants = [BatchPlant.from_overrides(AXES[a].overrides(v), p, policy.limits) for a, v in keys]
    x0 = point_starts(keys, n, seed_set, lambda k, rng: hover_states(k, policy.adaptive, rng=rng))
    st = BatchPlant.stack(plants, n)
    rec = _Recorder(policy, st.u_max, len(x0))
    t0 = time.perf_counter()
    m = fly_policy(rec, x0, np.full(len(x0), window), np.ones(len(x0)), plant=st,
            moment_lag=estimator_lag(len(x0)), backend=simulator())
    wall = round((time.perf_counter() - t0) / len(keys), 2)
    out = []
    for i, (axis, value) in enumerate(keys):
        sl = slice(i * n, (i + 1) * n)
        ok, crashed = m.success[sl], m.crashed[sl]
        fine = ~crashed
        off = steady_offset(m.final_pos_err[sl], np.linalg.norm(rec.last[sl, 3:6], axis=1))
        out.append({"controller": controller, "axis": axis, "value": value, "n": n, "window_s": window,
                    "seed_set": seed_set, "k": int(ok.sum()), "outcomes": outcomes(ok, crashed, rec.at_limit()[sl], off),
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
    from quad_model.filters import ButterworthLowPass
    from state_estimator.moment_estimator import MomentEstimatorConfig

    c = MomentEstimatorConfig.load()
    lp = ButterworthLowPass(3 * batch, c.cutoff_hz, c.rate_hz, c.filter_order)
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
                         window: float = WINDOW, seed_set: int = 0) -> list[dict]:
    """Points of the axes that act through the estimator (``Axis.estimator``: mocap latency,
    sensor noise), flown in the graph's loop with the EKF and moment estimator
    (``estimated_loop``): n vehicles per point, each starting at rest, hovering, at the
    position and yaw of a near-region initial state (the EKF starts from rest, as in the graph),
    drawn per point (``point_rng``). Rotor commands are not recorded here: no saturation class."""
    from gcnet_training.evaluate import CRASH_RULES, HOVER_TAIL
    from quad_model import hover_state, load_params

    from .estimated_loop import fly_estimated
    from flight_bringup.scenario import load_scenario

    p = load_params()
    starts = point_starts(keys, n, seed_set, lambda k, rng: hover_states(k, policy.adaptive, rng=rng))
    x0 = np.array([hover_state(p, s[0:3], float(s[8])) for s in starts])
    raws = []
    for a, v in keys:
        raw = load_scenario("hover_point", {**AXES[a].overrides(v), "controller": {"model": HOVER_CONTROLLERS[controller]}}).raw
        raws += [raw] * n
    t0 = time.perf_counter()
    res = fly_estimated(policy, x0, raws, window + HOVER_TAIL, CRASH_RULES, seed=SEED + 7919 * seed_set)
    wall = round((time.perf_counter() - t0) / len(keys), 2)
    ok = hover_verdicts(res.t, res.truth, res.crashed, window)
    final = np.linalg.norm(res.truth[-1, :, 0:3], axis=1)
    out = []
    for i, (axis, value) in enumerate(keys):
        sl = slice(i * n, (i + 1) * n)
        fine = ~res.crashed[sl]
        off = steady_offset(final[sl], np.linalg.norm(res.truth[-1, sl, 3:6], axis=1))
        out.append({"controller": controller, "axis": axis, "value": value, "n": n, "window_s": window,
                    "loop": "estimated", "seed_set": seed_set, "k": int(ok[sl].sum()),
                    "outcomes": outcomes(ok[sl], res.crashed[sl], None, off),
                    "success": float(np.mean(ok[sl])), "crashes": int(res.crashed[sl].sum()),
                    "arrival_median_s": None,
                    "energy_median": float(np.median(res.energy[sl][fine])) if fine.any() else None,
                    "final_error_median_m": float(np.median(final[sl][fine])) if fine.any() else None,
                    "wall_s": wall})
    return out


def track_start_states(n: int, p, rng: np.random.Generator) -> np.ndarray:
    """(n, 16) track starts drawn uniformly from verdicts.yaml's maps.track_start_box around hover
    at the track's first corner with the plan's start heading (track.yaml: 0, as the graph's
    track flights start): position, velocity, attitude, rates and rotor speeds offset."""
    from quad_model import hover_state

    from .verdicts import verdicts

    box = verdicts().maps.track_start_box
    traj = _track()
    x = np.tile(hover_state(p, np.asarray(traj.waypoints[0], dtype=float), float(traj.yaws[0])), (n, 1))
    half = np.concatenate([box.position_m, box.velocity_m_s, box.attitude_rad, box.rates_rad_s, [box.rotor_rpm] * 4])
    return x + rng.uniform(-1.0, 1.0, (n, 16)) * half


def fly_track_points(controller: str, keys: list[tuple[str, float]], seeds: int, seed_set: int = 0,
                     weight: bool = False, rng_axis: str | None = None, x0: np.ndarray | None = None) -> list[dict]:
    """The adaptive waypoint G&CNet on the track (gates switched within the tracker's radius, as
    the graph's track_gcnet flies it) for TRACK_LAPS laps within TRACK_DURATION, ``seeds`` starts
    per point (``track_start_states``, the point's own draws), with the side weight on top of the
    gap when ``weight`` (``rng_axis``: the name the draws are seeded with instead of the axis's, so
    that other flights can share them; ``x0``: (len(keys) * seeds, 16) starts given instead), at the
    graph's 500 Hz, with the moment an ideal estimator measures
    (``BatchPlant.unmodeled_moment``); success: the laps flown without a crash. Lap time: when
    the tracker counts the last lap (within its radius of the first corner)."""
    from gcnet_controller.models import model_path
    from gcnet_controller.policy import GcnetPolicy
    from gcnet_controller.targets import BatchTargets
    from gcnet_training.evaluate import GRAPH_PERIOD
    from quad_model import BatchSimulator, Disturbance, load_params
    from quad_model.crash import CrashRules

    from flight_bringup.scenario import load_scenario
    from quad_model.track import track_corners

    policy = GcnetPolicy.load(model_path(TRACK_CONTROLLERS[controller]))
    p = load_params()
    over = (lambda a, v: with_side_weight(a, v) if weight else AXES[a].overrides(v))
    plants = [BatchPlant.from_overrides(over(a, v), p, policy.limits) for a, v in keys]
    st = BatchPlant.stack(plants, seeds)
    B = len(keys) * seeds
    if x0 is None:
        x0 = point_starts([(rng_axis or a, v) for a, v in keys], seeds, seed_set,
                          lambda k, rng: track_start_states(k, p, rng))
    corners = np.array(track_corners())
    targets = BatchTargets(corners, B)   # what a TargetTracker per vehicle gives, to the bit
    path = st.command_path(B)
    lap_t = np.full(B, np.nan)
    energy = np.zeros(B)
    top, ticks = np.zeros(B), np.zeros(B)      # control ticks at the plant's u_max, of those flown
    u_max = np.reshape(st.u_max, (-1, 1))
    lag = estimator_lag(B)

    def control(t: float, x: np.ndarray) -> np.ndarray:
        done = (targets.update(x) == TRACK_LAPS) & np.isnan(lap_t)
        lap_t[done] = t
        inp = targets.network_input(x)
        m = lag(st.unmodeled_moment(p, x))
        u = np.asarray(policy(np.hstack([inp, m]) if policy.adaptive else inp), dtype=float)
        flying = np.isnan(lap_t)
        energy[:] += np.where(flying, np.sum(u * u, axis=1) * GRAPH_PERIOD, 0.0)
        ticks[:] += flying
        top[:] += flying & np.any(u >= u_max - 1e-3, axis=1)
        return path(u)

    crash = load_scenario("track_gcnet").raw["crash"]
    sim = BatchSimulator(st.params, policy.limits, dt=1e-3,
                         crash_rules=CrashRules(ground_z=crash["ground_z"], arena_half_size=crash["arena_half_size"]),
                         backend=simulator())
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
                    "seed_set": seed_set, "k": int(ok[sl].sum()),
                    "outcomes": outcomes(ok[sl], crashed[sl], (top / np.maximum(ticks, 1))[sl]),
                    "success": float(np.mean(ok[sl])), "crashes": int(crashed[sl].sum()),
                    "ok": [bool(v) for v in ok[sl]],
                    "crashed_each": [bool(v) for v in crashed[sl]],
                    "arrival_median_s": float(np.median(lap_t[sl][ok[sl]])) if ok[sl].any() else None,
                    "energy_median": float(np.median(energy[sl][ok[sl]])) if ok[sl].any() else None,
                    "final_error_median_m": None, "wall_s": wall})
    return out


def _dfbc_flights(plants: list[BatchPlant], alphas: list[float], x0: np.ndarray) -> tuple:
    """Vehicle b: the DFBC at alphas[b] on the track in plant b from x0[b] (perfect sensing),
    flown until the slowest vehicle's last planned lap (dfbc.yaml's laps_flown) -> (result,
    planned (B,) end times [s], stacked plant, sweep spec). Each vehicle is judged only to its
    own planned end."""
    from dfbc_indi.batch import BatchDfbc
    from dfbc_indi.controller import ROTOR_LIMITS, BatchPolicy, DfbcSetup
    from dfbc_indi.sweep import SweepSpec
    from quad_model import BatchSimulator, Disturbance, load_params

    setup = DfbcSetup.load()
    spec = SweepSpec.from_mapping(setup.raw.get("sweep"))
    traj = _track()
    p = load_params()
    lim = p.limits(ROTOR_LIMITS)
    st = BatchPlant.stack(plants, 1)
    B = len(plants)
    # every vehicle's DFBC in one vectorized step (one reference table per distinct alpha)
    inner = BatchPolicy(BatchDfbc(traj, p, lim, setup.gains, alphas, t0=0.0), st.params, st.force_scale)
    path = st.command_path(B)
    planned = np.array([traj.lap_times(a)[spec.laps_flown - 1] for a in alphas])
    sim = BatchSimulator(st.params, lim, dt=spec.sim_dt, backend=simulator())
    dist = Disturbance(moment=st.moment, force_scale=st.force_scale)
    commanded = []   # the DFBC's own commands, before the battery cap: what the graph's rotor_cmd holds

    def control(t: float, x: np.ndarray) -> np.ndarray:
        commanded.append(inner(t, x))
        return path(commanded[-1])

    # recorded every control tick: record k holds the command of control call k (the last twice)
    res = sim.run(x0, control, float(planned.max()), control_period=spec.control_period,
                  disturbance=dist, record_every=int(round(spec.control_period / spec.sim_dt)))
    res.u_commanded = np.array(commanded + commanded[-1:])[:len(res.t)]
    return res, planned, st, spec


@functools.lru_cache(maxsize=1)
def _track():
    """The DFBC's minimum-snap plan of the track (quad_model's track.yaml), planned once per process."""
    from dfbc_indi.controller import DfbcSetup
    from dfbc_indi.min_snap import plan_track

    setup = DfbcSetup.load()
    return plan_track(setup.track, setup.planner)


def _dfbc_judge(res, planned: np.ndarray, alphas: list[float], u_max, spec) -> dict:
    """Per vehicle of ``_dfbc_flights``, up to its planned end: crashed (and when, why),
    lost track (max error > lost_track_error), energy (of the DFBC's commands, as the graph's
    rotor_cmd gives it), max error, and rotor saturation (commands that reach the rotors' upper
    limit u_max: the fraction of ticks per rotor and the longest unbroken stretch [s])."""
    traj = _track()
    t = res.t
    B = len(alphas)
    plans = {a: traj.sample(t, a).pos for a in set(alphas)}   # one sampling per alpha, not per vehicle
    ref = np.stack([plans[a] for a in alphas], axis=1)                            # (K, B, 3)
    err = np.linalg.norm(res.x[:, :, 0:3] - ref, axis=2)                          # (K, B)
    crashed = res.crashed & (res.crash_time <= planned + 1e-9)
    end = np.where(crashed, res.crash_time, planned)
    flown = t[:, None] <= end[None, :]
    max_err = np.where(flown, err, 0.0).max(axis=0)
    dt = np.diff(t, append=t[-1])[:, None]
    energy = np.sum(np.where(flown, np.sum(res.u_commanded ** 2, axis=2) * dt, 0.0), axis=0)
    at_top = (res.u >= np.reshape(u_max, (1, -1, 1)) - 1e-3) & flown[:, :, None]   # (K, B, 4)
    sat_any = ((res.u <= 1e-3) | at_top) & flown[:, :, None]
    frac = at_top.sum(axis=0) / np.maximum(flown.sum(axis=0), 1)[:, None]          # (B, 4)
    step = float(np.median(np.diff(t)))
    longest = np.array([[_longest_run(at_top[:, b, r]) * step for r in range(4)] for b in range(B)])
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


def fly_dfbc_points(controller: str, keys: list[tuple[str, float]], seeds: int, seed_set: int = 0,
                    x0: np.ndarray | None = None) -> list[dict]:
    """The DFBC on the track (dfbc.yaml's laps_flown laps at the controller's alpha), perfect
    sensing, ``seeds`` starts per point (``track_start_states``, the point's own draws); success:
    flown to the end without a crash and never farther than dfbc.yaml's lost_track_error from the
    reference. ``x0``: (len(keys) * seeds, 16) starts given instead."""
    from dfbc_indi.controller import ROTOR_LIMITS
    from quad_model import load_params

    alpha = DFBC_CONTROLLERS[controller]
    p = load_params()
    lim = p.limits(ROTOR_LIMITS)
    plants = [BatchPlant.from_overrides(AXES[a].overrides(v), p, lim) for a, v in keys for _ in range(seeds)]
    B = len(plants)
    if x0 is None:
        x0 = point_starts(keys, seeds, seed_set, lambda k, rng: track_start_states(k, p, rng))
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
                    "seed_set": seed_set, "k": int(j["ok"][sl].sum()),
                    "outcomes": outcomes(j["ok"][sl], j["crashed"][sl], j["top_fraction"][sl].max(axis=1)),
                    "success": float(np.mean(j["ok"][sl])), "crashes": int(j["crashed"][sl].sum()),
                    "ok": [bool(v) for v in j["ok"][sl]],
                    "crashed_each": [bool(v) for v in j["crashed"][sl]],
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

    from flight_bringup.scenario import _deep_merge

    weight = copy.deepcopy(side_weight())
    gap = AXES[axis].overrides(value)
    if axis == "mass":
        weight["disturbances"]["side_weight"]["mass"] += gap["disturbances"]["side_weight"]["mass"]
        return weight
    return _deep_merge(weight, gap)


def fly_weight_points(keys: list[tuple[str, float]], alphas: list[float], seed_set: int = 0) -> list[dict]:
    """The fifth claim's search: the DFBC with the side weight plus gap (axis, value), flown at
    every alpha (one batch: keys x alphas vehicles, perfect sensing, from the first corner) ->
    per point the outcome of each alpha, the largest alpha that finishes, the first that fails
    and how, and its rotors' saturation at the upper limit (which rotor, for how long)."""
    from dfbc_indi.controller import ROTOR_LIMITS
    from quad_model import load_params

    p = load_params()
    lim = p.limits(ROTOR_LIMITS)
    plants = [BatchPlant.from_overrides(with_side_weight(a, v), p, lim) for a, v in keys for _ in alphas]
    every = [float(al) for _ in keys for al in alphas]
    # one start per point (the point's own draw), every alpha from it
    x0 = np.repeat(point_starts(keys, 1, seed_set, lambda k, rng: track_start_states(k, p, rng)), len(alphas), axis=0)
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
                    "seed_set": seed_set, "success": len(finished) / len(alphas),
                    "largest_finished_alpha": max(finished) if finished else None,
                    "first_failed_alpha": None if failed is None else failed["alpha"],
                    "first_failure": None if failed is None else failed["outcome"],
                    "flights": flights, "wall_s": wall,
                    "verdict": (f"finishes to alpha {max(finished) if finished else '-'}; " +
                                ("no failure" if failed is None else
                                 f"{failed['outcome']} at {failed['alpha']:g}, rotor {failed['longest_at_limit_rotor']} "
                                 f"at its limit for {failed['longest_at_limit_s']:.2f} s"))})
    return out
