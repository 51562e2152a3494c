"""Graph spot checks of the robustness maps (``flight-robustness spot``): points of a map flown
through the ROS 2 graph beside the batch point from the same start, and whether they agree."""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from quad_sim.gaps import AXES, BatchPlant

from .robustness_points import load_points, tolerated, write_json
from .robustness_flights import (CONTROLLERS, DFBC_CONTROLLERS, HOVER_CONTROLLERS, SEED, TRACK_CONTROLLERS,
                                 TRACK_DURATION, TRACK_LAPS, WINDOW, _track, estimator_lag, fly_dfbc_points,
                                 fly_track_points, hover_states, hover_verdicts)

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
    default sensor noise, the default process arrangement) and in the batch simulator (or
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
    target = np.array(load_scenario("hover_point").controller["targets"][0], dtype=float)
    s = load_scenario("hover_point", {**a.overrides(value), "duration": duration, "controller": {"model": model},
                                      "start": {"position": [float(v) for v in target + first[0:3]],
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
    end on this side). A map with fewer than three such points (nothing fails, or the range is
    the nominal alone) gets the other end of its range, then the next value past the edge."""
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
    past = None
    for end, side in ends:
        beyond = [v for v in vals if (v - end) * side > 0]
        if beyond:
            past = (end, side)
            out.append(("past", min(beyond, key=lambda v: abs(v - end))))
            break
    chosen = {v for _, v in out}
    extra = [("edge", end) for end, _ in ends if end not in chosen]
    if past is not None:
        extra += [("past", v) for v in sorted((v for v in vals if (v - past[0]) * past[1] > 0),
                                              key=lambda v: abs(v - past[0])) if v not in chosen]
    for role, v in extra:
        if len(out) >= 3:
            break
        if v not in {x for _, x in out}:
            out.append((role, v))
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
            write_json(path, r)
        done.append(r)
        progress(f"[{i + 1}/{len(todo)}] spot {c:15s} {AXES[a].describe(v):32s} {role:4s}  batch "
                 f"{'ok' if r['batch']['success'] else 'FAIL'}  graph {'ok' if r['graph']['success'] else 'FAIL'}  "
                 f"{'agree' if spot_agree(r)[0] else 'DISAGREE'}  ({time.monotonic() - t0:.0f} s in all)")
    return done


def load_spots(out: Path) -> list[dict]:
    return [json.loads(p.read_text()) for p in sorted((out / "spot").glob("*/*/*.json"))]
