"""Graph spot checks of the robustness maps (``flight-robustness spot``): points of a map flown
through the ROS 2 graph from ``starts`` of the map point's own draws (verdicts.yaml: spots.starts,
20), beside the batch simulator flown from the same starts; the report gives the graph's rate minus
the batch's with its interval (a disagreement beyond it is a finding).

The graph starts a flight hovering at a position and yaw (the scenario's ``start``), so both sides
fly each draw from rest at its position and heading: hover, the draw's position about the target;
track, the draw's position offset at the first corner.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from quad_sim.gaps import AXES, BatchPlant

from .robustness_flights import (CONTROLLERS, DFBC_CONTROLLERS, HOVER_CONTROLLERS, SEED, TRACK_CONTROLLERS,
                                 TRACK_DURATION, TRACK_LAPS, WINDOW, _track, estimator_lag, fly_dfbc_points,
                                 fly_track_points, hover_states, hover_verdicts, point_rng, track_start_states)
from .robustness_points import crossings, load_points, pooled, tolerated, write_json
from .verdicts import verdicts


def _fresh(out: Path, name: str) -> str:
    """A spot check's run name, its bag and run folder from an interrupted attempt removed."""
    import shutil

    for d in (out / name, out / f"{name}.run"):
        shutil.rmtree(d, ignore_errors=True)
    return name


def spot_starts(controller: str, axis: str, value: float, starts: int, draws: int | None = None) -> np.ndarray:
    """(starts, 16) the first ``starts`` of the map point's own draws (seed set 0, ``draws`` of
    them as the map drew; default maps.draws), as the graph can start them: at rest, hovering,
    at the draw's position and heading."""
    from quad_model import hover_state, load_params

    p = load_params()
    draws = max(starts, draws or verdicts().maps.draws)
    rng = point_rng(0, axis, value)
    if controller in HOVER_CONTROLLERS:
        x = hover_states(draws, controller == "hover_adaptive", rng=rng)[:starts]
    else:
        x = track_start_states(draws, p, rng)[:starts]
    return np.array([hover_state(p, s[0:3], float(s[8])) for s in x])


def spot_check(controller: str, axis: str, value: float, out: Path, starts: int | None = None,
               draws: int | None = None) -> dict:
    """One point of a map: ``starts`` (default spots.starts) of its draws flown through the ROS 2
    graph (the same gap as scenario overrides, default sensor noise, the default process
    arrangement) and in the batch simulator (or the estimator loop) from the same starts -> both
    sides' per-start verdicts, k of n each."""
    starts = starts or verdicts().spots.starts
    x0 = spot_starts(controller, axis, value, starts, draws)
    if controller in HOVER_CONTROLLERS:
        flights = [_spot_hover(controller, axis, value, x, out, i) for i, x in enumerate(x0)]
    elif controller in TRACK_CONTROLLERS or controller in DFBC_CONTROLLERS:
        flights = _spot_track(controller, axis, value, x0, out)
    else:
        raise ValueError(f"no spot checks for {controller!r}; known: {list(CONTROLLERS)}")
    side = (lambda key: {"k": int(sum(f[key]["success"] for f in flights)), "n": len(flights),
                         "crashes": int(sum(f[key]["crashed"] for f in flights))})
    return {"controller": controller, "axis": axis, "value": value, "batch": side("batch"), "graph": side("graph"),
            "flights": flights}


def _spot_hover(controller: str, axis: str, value: float, x0: np.ndarray, out: Path, i: int) -> dict:
    """Hover: the graph's hover_point from rest at x0's position about the target against the
    batch simulator (or, for an estimator axis, the estimator loop) from the same state."""
    from flight_analysis.bag_reader import read_flight
    from gcnet_controller.models import model_path
    from gcnet_controller.policy import GcnetPolicy
    from gcnet_training.evaluate import CRASH_RULES, HOVER_TAIL, fly_policy
    from quad_model import load_params

    from .estimated_loop import fly_estimated
    from flight_bringup.launcher import run_scenario
    from flight_bringup.scenario import load_scenario

    a = AXES[axis]
    model = HOVER_CONTROLLERS[controller]
    policy = GcnetPolicy.load(model_path(model))
    p = load_params()
    duration = WINDOW + HOVER_TAIL
    target = np.array(load_scenario("hover_point").controller["targets"][0], dtype=float)
    s = load_scenario("hover_point", {**a.overrides(value), "duration": duration, "controller": {"model": model},
                                      "start": {"position": [float(v) for v in target + x0[0:3]],
                                                "yaw": float(x0[8])}})
    if a.estimator:
        res = fly_estimated(policy, x0[None], [s.raw], duration, CRASH_RULES, seed=SEED)
        batch = {"success": bool(hover_verdicts(res.t, res.truth, res.crashed)[0]), "crashed": bool(res.crashed[0])}
    else:
        plant = BatchPlant.from_overrides(a.overrides(value), p, policy.limits)
        m = fly_policy(policy, x0[None], np.full(1, WINDOW), np.ones(1), plant=plant, moment_lag=estimator_lag(1))
        batch = {"success": bool(m.success[0]), "crashed": bool(m.crashed[0])}
    run = run_scenario(s, out, _fresh(out, f"{controller}_{axis}_{value:g}_{i}"), progress=False)
    fl = read_flight(run.bag, only={"truth"})
    x = fl.truth.v[:, None, :].copy()
    x[:, 0, 0:3] -= target
    crashed = np.array([bool(run.summary["crashed"])])
    graph = {"success": bool(hover_verdicts(fl.truth.t, x, crashed)[0]), "crashed": bool(crashed[0]),
             "final_error_m": float(np.linalg.norm(x[-1, 0, 0:3])), "bag": str(run.bag)}
    return {"start": [float(v) for v in x0[0:3]], "yaw": float(x0[8]), "batch": batch, "graph": graph}


def _spot_track(controller: str, axis: str, value: float, x0: np.ndarray, out: Path) -> list[dict]:
    """Track: the graph's track_gcnet / track_dfbc with the gap from each start against the batch
    flights from the same starts. G&CNet: success = 4 laps without a crash (the controller's lap
    event); DFBC: no crash and never lost_track_error off its reference up to its planned lap 4."""
    from dfbc_indi.controller import DfbcSetup
    from dfbc_indi.sweep import SweepSpec
    from flight_analysis.bag_reader import read_flight

    from flight_bringup.launcher import run_scenario
    from flight_bringup.scenario import load_scenario

    over = AXES[axis].overrides(value)
    if controller in TRACK_CONTROLLERS:
        b = fly_track_points(controller, [(axis, value)], len(x0), x0=x0)[0]
    else:
        b = fly_dfbc_points(controller, [(axis, value)], len(x0), x0=x0)[0]
    flights = []
    for i, x in enumerate(x0):
        start = {"start": {"position": [float(v) for v in x[0:3]], "yaw": float(x[8])}}
        if controller in TRACK_CONTROLLERS:
            s = load_scenario("track_gcnet", {**over, **start, "duration": TRACK_DURATION,
                                              "controller": {"model": TRACK_CONTROLLERS[controller]}})
        else:
            s = load_scenario("track_dfbc", {**over, **start,
                                             "controller": {"params": {"alpha": DFBC_CONTROLLERS[controller]}}})
        run = run_scenario(s, out, _fresh(out, f"{controller}_{axis}_{value:g}_{i}"), progress=False)
        fl = read_flight(run.bag, only={"truth"})
        crashed = bool(run.summary["crashed"])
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
        flights.append({"start": [float(v) for v in x[0:3]], "yaw": float(x[8]),
                        "batch": {"success": bool(b["ok"][i]), "crashed": bool(b["crashed_each"][i])},
                        "graph": {"success": bool(ok), "crashed": crashed, "bag": str(run.bag)}})
    return flights


def spot_points(points: list[dict], controller: str, axis: str, criterion: float | None = None) -> list[tuple[str, float]]:
    """The graph spot checks of one map (``points``: pooled records): (role, value) for the safe
    point (the nominal), the map's edge points (each value next to where the rate crosses the
    criterion: ``crossings``), and the first value past the tolerated range on each side that has
    one (when not an edge point already). A map where nothing crosses gets the ends of its
    tolerated range instead."""
    criterion = verdicts().maps.criterion if criterion is None else criterion
    vals = sorted(p["value"] for p in points if p["controller"] == controller and p["axis"] == axis)
    nominal = AXES[axis].nominal
    if nominal not in vals:
        return []
    out = [("safe", nominal)]
    chosen = {nominal}
    for v in crossings(points, controller, axis, criterion):
        if v not in chosen:
            out.append(("edge", v))
            chosen.add(v)
    r = tolerated(points, controller, axis, criterion)
    if r is not None:
        for end, side in ((r[0], -1), (r[1], +1)):
            beyond = [v for v in vals if (v - end) * side > 0]
            if beyond:
                v = min(beyond, key=lambda v: abs(v - end))
                if v not in chosen:
                    out.append(("past", v))
                    chosen.add(v)
        if len(out) == 1:
            out += [("edge", v) for v in sorted({r[0], r[1]}) if v not in chosen]
    return out


def spot_path(out: Path, controller: str, axis: str, value: float) -> Path:
    return out / "spot" / controller / axis / f"{value:g}.json"


def spot_sweep(out: Path, controllers: list[str], axes: list[str], progress=print, starts: int | None = None) -> list[dict]:
    """Fly the spot checks (``spot_points``) of every map of the points under ``out`` that are not
    on disk yet (or were flown with fewer starts) -> all spot checks of those maps (resumable as
    the sweep)."""
    from flight_analysis.intervals import difference

    rule = verdicts()
    starts = starts or rule.spots.starts
    points = pooled(load_points(out), rule.maps.confidence)
    todo = [(c, a, role, v) for c in controllers for a in axes for role, v in spot_points(points, c, a)]
    draws = {(p["controller"], p["axis"], p["value"]): p["n"] // max(len(p["seed_sets"]), 1) for p in points}
    done = []
    t0 = time.monotonic()
    for i, (c, a, role, v) in enumerate(todo):
        path = spot_path(out, c, a, v)
        r = json.loads(path.read_text()) if path.is_file() else None
        if r is None or r["graph"]["n"] < starts:
            r = spot_check(c, a, v, out / "spot_bags", starts, draws.get((c, a, v)))
            r["role"] = role
            write_json(path, r)
        done.append(r)
        d, lo, hi = difference(r["graph"]["k"], r["graph"]["n"], r["batch"]["k"], r["batch"]["n"], rule.maps.confidence)
        progress(f"[{i + 1}/{len(todo)}] spot {c:15s} {AXES[a].describe(v):32s} {role:4s}  batch "
                 f"{r['batch']['k']}/{r['batch']['n']}  graph {r['graph']['k']}/{r['graph']['n']}  difference "
                 f"{100 * d:+.0f} [{100 * lo:+.0f}, {100 * hi:+.0f}]  ({time.monotonic() - t0:.0f} s in all)")
    return done


def load_spots(out: Path) -> list[dict]:
    return [r for r in (json.loads(p.read_text()) for p in sorted((out / "spot").glob("*/*/*.json")))
            if "k" in r.get("batch", {})]
