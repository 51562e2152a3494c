"""Offline closed-loop evaluation of a G&CNet in quad_model.BatchSimulator (issue 4).

Held-out initial states (never seen in training) come from: the test split of the shards the
model was trained on, every trajectory of shards the (growing) dataset wrote after the training
snapshot (the model's metadata lists its shards), both with the optimal T and energy the OCP
found, and optionally fresh states drawn uniformly from the scenario's box with another seed and
solved here with the same OCP (cached in an .npz). Each is
flown by the ONNX policy through gcnet_controller.GcnetPolicy (the runtime code) in the problem
frame, target at the origin.

Metrics per initial state:
  hover     reach and hold: within 0.1 m, 0.1 m/s and 5 deg (roll, pitch, yaw) from
            T_opt + 2 s at the latest until the end of the flight; arrival time = the start of
            the final stay inside that tolerance
  waypoint  pass: through the 0.1 m sphere around the origin with yaw and the velocity
            direction within 5 deg of pi/4; arrival time = the first such instant. The
            velocity direction is the course atan2(vy, vx), what the target's vy/vx = tan(pi/4)
            constrains; the climb angle (vz against the horizontal speed) is reported beside
            it, since v_z = 0 holds only at the optimal T and the flights cross the sphere
            slightly early or late
  energy    integral of ||u||^2 over [0, T_opt] against the optimal energy of the same state
  crash     quad_model crash rules in the problem frame (see CRASH_RULES)

Adaptive models fly under the constant M_ext of each initial state as a real disturbance, with
the true M_ext as input; the contrast runs the nominal model (hover) or the adaptive model fed
M_ext = 0 (waypoint) under the same disturbance.
"""
from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from gcnet_controller.policy import GcnetPolicy
from quad_model import BatchSimulator, CrashRules, Disturbance, load_params
from quad_model.state import NX

from .scenario_info import scenario_info
from .scenarios import load_ocp_scenario

# problem frame: the target is at the origin, so the 0 m NED floor of the default rules would be
# the target height; a floor 3 m below it and a 10 m arena half-size keep the rules meaningful
CRASH_RULES = CrashRules(ground_z=3.0, arena_half_size=10.0)
POS_TOL = 0.1            # m
VEL_TOL = 0.1            # m/s
ANG_TOL = math.radians(5.0)
HOLD_MARGIN = 2.0        # s after T_opt by which the hover target must be reached
HOVER_TAIL = 4.0         # s flown after the largest T_opt (hold check window)
WAYPOINT_TAIL = 1.0      # s flown after the largest T_opt
WAYPOINT_CRASH_MARGIN = 0.25  # s after T_opt up to which a crash of a flight that never passed counts
FRESH_SEED = 20_240_901  # fresh held-out states: a seed no dataset uses (checked)
GRAPH_PERIOD = 0.002     # s, the graph's control period (flights under a reality gap)


@dataclass
class HeldOut:
    """Held-out initial states. x0 (B, nx) SPEC units; T_opt, E_opt (B,); source (B,) str."""

    x0: np.ndarray
    T_opt: np.ndarray
    E_opt: np.ndarray
    source: np.ndarray

    def __len__(self) -> int:
        return len(self.x0)

    @staticmethod
    def concat(parts: list["HeldOut"]) -> "HeldOut":
        parts = [p for p in parts if len(p)]
        return HeldOut(*(np.concatenate([getattr(p, f) for p in parts])
                         for f in ("x0", "T_opt", "E_opt", "source")))


def _shard_path(data_dir: Path, entry: dict) -> Path:
    for cand in (data_dir / entry["file"], data_dir / "shards" / entry["file"]):
        if cand.is_file():
            return cand
    raise FileNotFoundError(f"{data_dir}: shard {entry['file']!r} of the manifest is missing")


def dataset_initial_states(data_dir: str | os.PathLike, split: str = "test",
                           trained_shards: list[str] | None = None) -> HeldOut:
    """x0, T, energy of the successful trajectories of a dataset split.

    split: 'test', 'train' or 'all' by the dataset's split rule ('train' limited to
    ``trained_shards`` when given); or 'held-out' with
    ``trained_shards`` (the shard files a model was trained on, from its metadata): the test
    split of those shards plus every trajectory of shards written after the training snapshot
    (a growing dataset keeps producing states the model never saw).
    """
    from .dataset import is_test  # the dataset engineer's split rule (contract)

    if split not in ("test", "train", "all", "held-out"):
        raise ValueError(f"split must be test, train, all or held-out, got {split!r}")
    if split == "held-out" and trained_shards is None:
        raise ValueError("split 'held-out' needs the trained shard list")
    trained = set(trained_shards or [])
    data_dir = Path(data_dir)
    manifest = json.loads((data_dir / "manifest.json").read_text())
    xs, Ts, Es, src = [], [], [], []
    for entry in sorted(manifest.get("shards", []), key=lambda e: e["file"]):
        with np.load(_shard_path(data_dir, entry)) as z:
            ok = np.asarray(z["success"], dtype=bool)
            test = np.asarray(is_test(z["traj_id"], manifest), dtype=bool)
            label = f"{split}-split"
            if trained and split == "train" and entry["file"] not in trained:
                continue
            if split == "held-out":
                if entry["file"] in trained:
                    ok &= test
                    label = "test-split"
                else:
                    label = "later-shards"
            elif split != "all":
                ok &= test if split == "test" else ~test
            xs.append(z["x0"][ok]), Ts.append(z["T"][ok]), Es.append(z["energy"][ok])
            src.append(np.full(int(ok.sum()), label, dtype=object))
    if not xs:
        raise ValueError(f"{data_dir}: the manifest lists no shards")
    return HeldOut(np.concatenate(xs), np.concatenate(Ts), np.concatenate(Es), np.concatenate(src))


#: fresh states a worker solves at a time (and the cache's step)
FRESH_CHUNK = 25


def solve_fresh(scenario_name: str, n: int, seed: int = FRESH_SEED, N: int = 100,
                cache: str | os.PathLike | None = None, log=print, vehicle: str | None = None,
                workers: int = 1, scheduler: str | None = None) -> HeldOut:
    """n fresh initial states drawn uniformly from the box (seed), solved with the OCP of
    ``vehicle`` (a vehicle file's name; default: the default vehicle).

    Each state is solved cold (from the straight-line guess, as its own problem), in chunks of
    ``FRESH_CHUNK`` on ``workers`` local processes or on the Dask cluster at ``scheduler``; the
    results do not depend on either. Failed solves are dropped (reported). With ``cache``, solved
    states are stored there (.npz, written atomically as each run of finished chunks completes)
    and a later call continues from them.
    """
    from .dataset import DEFAULT_WALK_STEP, ShardTask, _run_dask, _run_local, solve_shard

    scen = load_ocp_scenario(scenario_name, vehicle=vehicle)
    x_all = scen.sample_uniform(np.random.default_rng(seed), n)
    done = {"x0": np.zeros((0, scen.nx)), "T": np.zeros(0), "energy": np.zeros(0),
            "success": np.zeros(0, dtype=bool)}
    cache_path = Path(cache) if cache is not None else None
    if cache_path is not None and cache_path.is_file():
        with np.load(cache_path) as z:
            if int(z["seed"]) != seed or int(z["N"]) != N or str(z["scenario"]) != scenario_name:
                raise ValueError(f"{cache_path} holds another scenario/seed/N; remove it or pick another")
            done = {k: z[k] for k in done}
        if not np.allclose(done["x0"], x_all[:len(done["x0"])]):
            raise ValueError(f"{cache_path}: cached states are not the ones of seed {seed}")
    t0 = time.monotonic()

    def save():
        if cache_path is None:
            return
        cache_path.parent.mkdir(parents=True, exist_ok=True)
        tmp = cache_path.with_name(cache_path.stem + ".tmp.npz")
        np.savez(tmp, scenario=scenario_name, seed=seed, N=N, **done)
        os.replace(tmp, cache_path)

    start = len(done["x0"])
    tasks = [ShardTask(scen, N, seed, k, first, min(FRESH_CHUNK, n - first), DEFAULT_WALK_STEP,
                       x_all[first:first + FRESH_CHUNK], warm=False)
             for k, first in enumerate(range(start, n, FRESH_CHUNK))]
    waiting: dict[int, dict] = {}   # chunks finished ahead of an earlier one: kept until it comes
    next_chunk = 0

    def finished(result: dict) -> None:
        nonlocal next_chunk
        waiting[result["index"]] = result["arrays"]
        while next_chunk in waiting:
            a = waiting.pop(next_chunk)
            next_chunk += 1
            for k in done:
                done[k] = np.concatenate([done[k], np.asarray(a[k], dtype=done[k].dtype)])
            save()
            log(f"{scenario_name}: solved {len(done['x0'])}/{n} fresh states "
                f"({int(done['success'].sum())} ok, {time.monotonic() - t0:.0f} s)")

    if tasks and scheduler is not None:
        _run_dask(scheduler, tasks, finished, None)
    elif tasks and workers > 1:
        _run_local(workers, tasks, finished, None)
    else:
        for t in tasks:
            finished(solve_shard(t))
    ok = done["success"].astype(bool)
    if (~ok).any():
        log(f"{scenario_name}: {int((~ok).sum())} fresh solves failed and are left out")
    x0 = done["x0"][ok]
    return HeldOut(x0, done["T"][ok], done["energy"][ok], np.full(len(x0), "fresh", dtype=object))


def assert_unseen(held: HeldOut, data_dir: str | os.PathLike,
                  trained_shards: list[str] | None = None) -> int:
    """Raise if any held-out x0 equals a training x0 (the train split of the trained shards, or
    of all shards when they are unknown); return the number of training x0 compared."""
    train = dataset_initial_states(data_dir, "train", trained_shards).x0
    if len(train) and len(held):
        seen = {row.tobytes() for row in np.ascontiguousarray(train, dtype=np.float64)}
        clash = [i for i, row in enumerate(np.ascontiguousarray(held.x0, dtype=np.float64))
                 if row.tobytes() in seen]
        if clash:
            raise ValueError(f"{len(clash)} held-out initial states are in the training split")
    return len(train)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


@dataclass
class FlightMetrics:
    """Per initial state (B,) arrays of one closed-loop condition."""

    success: np.ndarray        # bool: hover reach and hold / waypoint pass
    crashed: np.ndarray        # bool
    crash_reason: np.ndarray   # str
    arrival: np.ndarray        # [s], nan if never
    energy: np.ndarray         # integral ||u||^2 over [0, T_opt]
    T_opt: np.ndarray
    E_opt: np.ndarray
    final_pos_err: np.ndarray  # [m] at the end (hover) / closest approach (waypoint)
    sample_xy: np.ndarray      # (K, b, 3) positions of a few vehicles for plots
    yaw_err: np.ndarray | None = None   # waypoint: |yaw - pi/4| at closest approach [rad]
    vel_err: np.ndarray | None = None   # waypoint: course error |atan2(vy, vx) - pi/4| there [rad]
    climb: np.ndarray | None = None     # waypoint: |climb angle| of the velocity there [rad]

    def summary(self) -> dict:
        ok = self.success
        er = self.energy / self.E_opt
        ar = self.arrival / self.T_opt
        fine = ~self.crashed
        d = {
            "n": int(len(ok)),
            "success_fraction": float(np.mean(ok)),
            "crashes": int(self.crashed.sum()),
            "crash_reasons": {r: int(np.sum(self.crash_reason == r)) for r in set(self.crash_reason) if r},
            "energy_ratio_median": float(np.median(er[fine])) if fine.any() else math.nan,
            "energy_ratio_p05": float(np.percentile(er[fine], 5)) if fine.any() else math.nan,
            "energy_ratio_p95": float(np.percentile(er[fine], 95)) if fine.any() else math.nan,
            "arrival_ratio_median": float(np.nanmedian(ar[ok])) if ok.any() else math.nan,
            "arrival_minus_Topt_median_s": float(np.nanmedian((self.arrival - self.T_opt)[ok])) if ok.any() else math.nan,
            "final_pos_err_median_m": float(np.median(self.final_pos_err[fine])) if fine.any() else math.nan,
            "final_pos_err_p90_m": float(np.percentile(self.final_pos_err[fine], 90)) if fine.any() else math.nan,
            "final_within_0.25m_fraction": float(np.mean(fine & (self.final_pos_err < 0.25))),
            "final_within_0.5m_fraction": float(np.mean(fine & (self.final_pos_err < 0.5))),
        }
        if self.yaw_err is not None:
            near = self.final_pos_err < POS_TOL
            d["within_sphere_fraction"] = float(np.mean(near))
            d["yaw_ok_at_closest_fraction"] = float(np.mean(self.yaw_err < ANG_TOL))
            d["vel_dir_ok_at_closest_fraction"] = float(np.mean(self.vel_err < ANG_TOL))
            d["yaw_err_at_closest_median_deg"] = float(np.degrees(np.nanmedian(self.yaw_err)))
            d["vel_err_at_closest_median_deg"] = float(np.degrees(np.nanmedian(self.vel_err)))
            d["climb_at_closest_median_deg"] = float(np.degrees(np.nanmedian(self.climb)))
            d["climb_ok_at_closest_fraction"] = float(np.mean(self.climb < ANG_TOL))
        return d


def fly_policy(policy: GcnetPolicy, x0: np.ndarray, T_opt: np.ndarray, E_opt: np.ndarray,
        m_ext: np.ndarray | None = None, feed_m_ext: bool = True, dt: float = 1e-3,
        n_plot: int = 25, plant=None, moment_lag=None, backend: str = "numpy") -> FlightMetrics:
    """Fly (B, 16) states x0 under ``policy``; m_ext (B, 3) [N m] is a real disturbance.

    feed_m_ext: an adaptive policy gets the true m_ext as input (else zeros); a nominal policy
    never gets it. ``plant``: a reality gap (``quad_sim.gaps.BatchPlant``: the plant's own
    coefficients, added mass, external moment, battery sag, command delay); the policy then runs
    at the graph's 500 Hz, and an adaptive policy gets the moment the nominal model does not
    explain (``plant.unmodeled_moment``, what an ideal onboard estimator measures) plus m_ext,
    passed through ``moment_lag`` ((B, 3) -> (B, 3) once per control tick, e.g. the onboard
    estimator's filter) when given. ``backend``: the batch simulator's (numpy, compiled, auto).
    """
    x0 = np.asarray(x0, dtype=float)[:, :NX]
    B = len(x0)
    p = policy_vehicle(policy)   # the vehicle the network was made for
    task = policy.task
    sim = BatchSimulator(p if plant is None else plant.params, policy.limits, dt=dt, crash_rules=CRASH_RULES,
                         backend=backend)
    period = dt if plant is None else GRAPH_PERIOD
    path = None if plant is None else plant.command_path(B)   # battery cap and command delay
    m_in = None
    if policy.adaptive:
        m_in = (m_ext if (m_ext is not None and feed_m_ext) else np.zeros((B, 3))).astype(float)
    energy = np.zeros(B)
    last_out = np.zeros(B)          # hover: last instant outside the tolerance
    passed_at = np.full(B, np.nan)  # waypoint: first pass instant
    closest = np.full(B, np.inf)
    closest_seen = np.full(B, np.inf)   # waypoint: yaw / velocity-direction errors at closest approach
    yaw_err_at = np.full(B, np.nan)
    vel_err_at = np.full(B, np.nan)
    climb_at = np.full(B, np.nan)
    closest_t = np.full(B, np.nan)

    def control(t: float, x: np.ndarray) -> np.ndarray:
        m = m_in
        if m is not None and plant is not None and feed_m_ext:
            m = m + plant.unmodeled_moment(p, x)
            if moment_lag is not None:
                m = moment_lag(m)
        inp = x if m is None else np.hstack([x, m])
        u = np.asarray(policy(inp), dtype=float)
        energy[:] += np.where(t < T_opt, np.sum(u * u, axis=1) * period, 0.0)
        if path is not None:
            u = path(u)
        pos = np.linalg.norm(x[:, 0:3], axis=1)
        if task == "hover":
            inside = ((pos < POS_TOL) & (np.linalg.norm(x[:, 3:6], axis=1) < VEL_TOL)
                      & (np.max(np.abs(_wrap(x[:, 6:9])), axis=1) < ANG_TOL))
            last_out[~inside] = t + period
        else:
            closest[:] = np.minimum(closest, pos)
            course_err = np.abs(_wrap(np.arctan2(x[:, 4], x[:, 3]) - math.pi / 4))
            ok = ((pos < POS_TOL) & (np.abs(_wrap(x[:, 8] - math.pi / 4)) < ANG_TOL)
                  & (course_err < ANG_TOL))
            passed_at[:] = np.where(np.isnan(passed_at) & ok, t, passed_at)
            nearer = pos < closest_seen
            closest_seen[nearer] = pos[nearer]
            yaw_err_at[nearer] = np.abs(_wrap(x[nearer, 8] - math.pi / 4))
            vel_err_at[nearer] = course_err[nearer]
            climb_at[nearer] = np.abs(np.arctan2(x[nearer, 5], np.hypot(x[nearer, 3], x[nearer, 4])))
            closest_t[nearer] = t
        return u

    duration = float(np.max(T_opt)) + (HOVER_TAIL if task == "hover" else WAYPOINT_TAIL)
    if plant is None:
        dist = Disturbance(moment=m_ext) if m_ext is not None else None
    else:
        moment = plant.moment if m_ext is None else plant.moment + m_ext
        dist = Disturbance(moment=moment if np.any(moment) else None, force_scale=plant.force_scale)
    res = sim.run(x0, control, duration, control_period=None if plant is None else GRAPH_PERIOD,
                  disturbance=dist, record_every=20)
    crashed = res.crashed
    if task == "hover":
        t_end = res.t[-1]
        arrival = np.where(last_out < t_end - 1e-9, last_out, np.nan)
        success = ~crashed & (arrival <= T_opt + HOLD_MARGIN)
        final_err = np.linalg.norm(res.final_state[:, 0:3], axis=1)
    else:
        arrival = passed_at
        # past the waypoint the net is outside its problem (a flight switches to the next
        # target there): only a crash before the pass counts
        # a crash counts before the pass, or before T_opt + WAYPOINT_CRASH_MARGIN when it never
        # passes (later the flight is past its waypoint, out of the problem, in either case)
        horizon = np.where(np.isnan(passed_at), T_opt + WAYPOINT_CRASH_MARGIN, passed_at)
        crashed = crashed & (res.crash_time <= horizon)
        success = ~crashed & ~np.isnan(passed_at)
        final_err = closest
    idx = np.linspace(0, B - 1, min(n_plot, B)).astype(int)
    reason = np.where(crashed, np.asarray(res.crash_reason, dtype=str), "")
    return FlightMetrics(success, crashed, reason, arrival,
                         energy, np.asarray(T_opt, float), np.asarray(E_opt, float), final_err,
                         res.x[:, idx, 0:3], None if task == "hover" else yaw_err_at,
                         None if task == "hover" else vel_err_at, None if task == "hover" else climb_at)


def fly_unsolved(policy: GcnetPolicy, x0: np.ndarray, window: float) -> FlightMetrics:
    """Fly (B, nx) states that have no optimal solution yet, judged as by ``fly_policy``.

    window [s] stands in for the optimal times (hover: the hold must start by window + 2 s;
    waypoint: a crash counts up to window + 0.25 s unless the pass came first): with the
    longest optimal time of a dataset only flights that fail however long they take are
    failures. Energies are not comparable (no optimum). An adaptive policy flies under its
    states' M_ext, as disturbance and input.
    """
    x0 = np.asarray(x0, dtype=float)
    if x0.ndim != 2 or x0.shape[1] != policy.n_inputs:
        raise ValueError(f"x0 must be (B, {policy.n_inputs}), got {x0.shape}")
    B = len(x0)
    return fly_policy(policy, x0, np.full(B, float(window)), np.ones(B),
               x0[:, NX:NX + 3] if policy.adaptive else None)


def unsolved_draw_check(model: str | os.PathLike, scenario_name: str, n: int, window: float,
                        seed: int) -> dict:
    """Success and crashes of ``model`` on n uniform box draws (seed), solved by no OCP.

    Flying is cheap and solving is not: 48,000 draws fly in minutes where 1,000 solves take
    many, so this measures the failure rate with a sample large enough to tell 99 % from 98 %.
    """
    vehicle = GcnetPolicy.load(model).vehicle[0]
    info = scenario_info(scenario_name, vehicle)
    pol = GcnetPolicy.load(model, expect_variant=info.variant, expect_task=info.task,
                           expect_limits=info.limits())
    x0 = load_ocp_scenario(scenario_name, vehicle=vehicle).sample_uniform(np.random.default_rng(seed), n)
    m = fly_unsolved(pol, x0, window)
    return {"n": int(n), "seed": int(seed), "window_s": float(window),
            "success_fraction": float(np.mean(m.success)), "failures": int(np.sum(~m.success)),
            "crashes": int(np.sum(m.crashed))}


def evaluate(model: str | os.PathLike, held: HeldOut, scenario_name: str,
             contrast_model: str | os.PathLike | None = None) -> dict[str, FlightMetrics]:
    """Closed-loop conditions of a model on held-out states -> {condition label: metrics}."""
    info = scenario_info(scenario_name, GcnetPolicy.load(model).vehicle[0])
    pol = GcnetPolicy.load(model, expect_variant=info.variant, expect_task=info.task,
                           expect_limits=info.limits())
    out: dict[str, FlightMetrics] = {}
    if not info.adaptive:
        out["nominal model, no M_ext"] = fly_policy(pol, held.x0, held.T_opt, held.E_opt)
        return out
    m_ext = held.x0[:, NX:NX + 3]
    out["adaptive model, M_ext known"] = fly_policy(pol, held.x0, held.T_opt, held.E_opt, m_ext)
    if contrast_model is not None:
        nom = GcnetPolicy.load(contrast_model, expect_variant="nominal", expect_task=info.task,
                               expect_limits=info.limits())
        out["nominal model, same M_ext"] = fly_policy(nom, held.x0, held.T_opt, held.E_opt, m_ext)
    out["adaptive model fed M_ext = 0, same M_ext"] = fly_policy(pol, held.x0, held.T_opt, held.E_opt,
                                                          m_ext, feed_m_ext=False)
    return out


def unsolved_text(u: dict, label: str) -> str:
    """One Markdown sentence of an ``unsolved_draw_check`` result."""
    return (f"On {u['n']:,} further uniform draws of the box (seed {u['seed']}), flown but not solved "
            f"(no optimal time: judged with a {u['window_s']:.2f} s window, the longest optimal time "
            f"of the held-out states), {label}: **{100 * u['success_fraction']:.2f} %** succeed, "
            f"{u['failures']} fail, {u['crashes']} crash.")


def write_report(out_dir: str | os.PathLike, model: str | os.PathLike, scenario_name: str,
                 held: HeldOut, results: dict[str, FlightMetrics], command: str = "",
                 unsolved: dict | None = None) -> dict:
    """report.md, report.png and metrics.json into out_dir; returns the metrics dict.

    unsolved: an ``unsolved_draw_check`` result of the model (its first condition), reported beside.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    info = scenario_info(scenario_name)
    pol = GcnetPolicy.load(model)
    summaries = {label: m.summary() for label, m in results.items()}
    sources = {s: int(np.sum(held.source == s)) for s in sorted(set(held.source))}
    # walks give correlated states (a shard's failures cluster in one corner of the box), so
    # each kind of held-out state is reported on its own too
    masks = {src: held.source == src for src in sources}
    by_source = {label: {src: {"n": sources[src], "success_fraction": float(np.mean(m.success[k])),
                               "crashes": int(np.sum(m.crashed[k]))}
                         for src, k in masks.items()} for label, m in results.items()}
    metrics = {"model": str(model), "scenario": scenario_name, "n_held_out": len(held),
               "sources": sources, "by_source": by_source, "test_mse": pol.test_mse,
               "criteria": {"pos_tol_m": POS_TOL, "vel_tol_m_s": VEL_TOL,
                            "ang_tol_deg": math.degrees(ANG_TOL), "hold_margin_s": HOLD_MARGIN,
                            "crash_rules": asdict(CRASH_RULES)},
               "conditions": summaries, "command": command}
    if unsolved is not None:
        metrics["unsolved_draws"] = unsolved
    (out / "metrics.json").write_text(json.dumps(metrics, indent=1, default=str))

    what = ("reach and hold (0.1 m, 0.1 m/s, 5 deg by T_opt + 2 s, until the end)"
            if info.task == "hover" else
            "pass through the 0.1 m sphere with yaw and velocity direction (course atan2(vy, vx)) "
            "within 5 deg of pi/4")
    lines = [f"# Closed-loop evaluation: {scenario_name}", "",
             f"Model `{model}` (test MSE {pol.test_mse:.3e}), {len(held)} held-out initial "
             f"states ({', '.join(f'{v} {k}' for k, v in sources.items())}), never in the "
             f"training split; flown in quad_model.BatchSimulator (RK4, dt 1 ms, policy every "
             f"step) in the problem frame with crash floor 3 m below the target and a 10 m "
             f"arena half-size.", "", f"Success = {what}.", "",
             "| condition | n | success | crashes | energy / optimal (median, p5-p95) | "
             "arrival / T_opt (median) | arrival - T_opt (median) |",
             "|---|---|---|---|---|---|---|"]
    for label, s in summaries.items():
        lines.append(f"| {label} | {s['n']} | {100 * s['success_fraction']:.1f} % | {s['crashes']} | "
                     f"{s['energy_ratio_median']:.4f} ({s['energy_ratio_p05']:.3f}-{s['energy_ratio_p95']:.3f}) | "
                     f"{s['arrival_ratio_median']:.3f} | {s['arrival_minus_Topt_median_s']:+.3f} s |")
    if unsolved is not None:
        lines += ["", unsolved_text(unsolved, next(iter(summaries)))]
    lines += ["", "By kind of held-out state:", "", "| condition | " + " | ".join(sources) + " |",
              "|---|" + "---|" * len(sources)]
    for label, per in by_source.items():
        lines.append(f"| {label} | " + " | ".join(
            f"{100 * v['success_fraction']:.1f} % of {v['n']}, {v['crashes']} crashes" for v in per.values()) + " |")
    lines += ["", "Position error at the end of the flight (hover) or closest approach (waypoint), "
              "median and p90 over the crash-free flights, fractions of all flights:", "",
              "| condition | median | p90 | < 0.25 m | < 0.5 m |", "|---|---|---|---|---|"]
    for label, s in summaries.items():
        lines.append(f"| {label} | {s['final_pos_err_median_m']:.3f} m | {s['final_pos_err_p90_m']:.3f} m | "
                     f"{100 * s['final_within_0.25m_fraction']:.1f} % | {100 * s['final_within_0.5m_fraction']:.1f} % |")
    if info.task == "waypoint":
        lines += ["", "Where the passes are lost (at each flight's closest approach to the waypoint):", "",
                  "| condition | within 0.1 m | yaw within 5 deg | course within 5 deg | "
                  "median yaw error | median course error | median climb angle | climb within 5 deg |",
                  "|---|---|---|---|---|---|---|---|"]
        for label, s in summaries.items():
            lines.append(f"| {label} | {100 * s['within_sphere_fraction']:.1f} % | "
                         f"{100 * s['yaw_ok_at_closest_fraction']:.1f} % | "
                         f"{100 * s['vel_dir_ok_at_closest_fraction']:.1f} % | "
                         f"{s['yaw_err_at_closest_median_deg']:.1f} deg | {s['vel_err_at_closest_median_deg']:.1f} deg | "
                         f"{s['climb_at_closest_median_deg']:.1f} deg | {100 * s['climb_ok_at_closest_fraction']:.1f} % |")
    lines += ["", "![evaluation](report.png)", ""]
    if command:
        lines += ["Command:", "", "```", command, "```", ""]
    (out / "report.md").write_text("\n".join(lines))

    fig, axes = plt.subplots(2, 2, figsize=(11, 8))
    ax = axes[0, 0]
    for label, m in results.items():
        er = (m.energy / m.E_opt)[~m.crashed]
        ax.hist(np.clip(er, 0.8, 1.5), bins=70, range=(0.8, 1.5), histtype="step", label=label)
    ax.axvline(1.0, color="k", lw=0.8)
    ax.set_xlabel("energy over [0, T_opt] / optimal energy (clipped to 0.8..1.5)")
    ax.set_ylabel("initial states")
    ax.legend(fontsize=7)
    ax = axes[0, 1]
    for label, m in results.items():
        ar = (m.arrival / m.T_opt)[m.success]
        ax.hist(np.clip(ar, 0.0, 3.0), bins=60, range=(0, 3), histtype="step", label=label)
    ax.axvline(1.0, color="k", lw=0.8)
    ax.set_xlabel("arrival time / T_opt (successful flights)")
    ax.legend(fontsize=7)
    first = next(iter(results.values()))
    ax = axes[1, 0]
    for i in range(first.sample_xy.shape[1]):
        ax.plot(first.sample_xy[:, i, 1], first.sample_xy[:, i, 0], lw=0.8)
    ax.plot(0, 0, "k+", ms=12)
    ax.set_xlabel("y east [m]")
    ax.set_ylabel("x north [m]")
    ax.set_title(f"top view, {first.sample_xy.shape[1]} flights: {next(iter(results))}", fontsize=8)
    ax.set_aspect("equal", "datalim")
    ax = axes[1, 1]
    for label, m in results.items():
        e = np.sort(m.final_pos_err[~m.crashed])
        ax.semilogx(np.maximum(e, 1e-4), np.linspace(0, 1, len(e)), label=label)
    ax.axvline(POS_TOL, color="k", lw=0.8)
    ax.set_xlabel("final position error [m]" if info.task == "hover" else "closest approach [m]")
    ax.set_ylabel("fraction of initial states")
    ax.legend(fontsize=7)
    fig.suptitle(f"{scenario_name}: {len(held)} held-out initial states")
    fig.tight_layout()
    fig.savefig(out / "report.png", dpi=100)
    plt.close(fig)
    return metrics


def policy_vehicle(policy: GcnetPolicy):
    """The model parameters of the vehicle a network was made for (its metadata's ``vehicle``)."""
    return load_params(vehicle=policy.vehicle[0])
