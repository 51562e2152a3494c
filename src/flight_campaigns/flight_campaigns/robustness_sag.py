"""Claim 5 said as it is (``flight-robustness sag``): with the side weight, the DFBC's first failing
alpha as a function of battery sag, and the G&CNet's own first failing sag, by verdicts.yaml's
sag_curve rule.

Per sag value (sag_curve.sag_percent, 0-40 % in 1 % steps): ``starts`` track starts drawn from
maps.track_start_box with the sag's own generator (``point_rng``), the same for every alpha; the
DFBC flies them at sag_curve.alphas in ascending blocks of ALPHA_BLOCK until an alpha fails (its
finishing rate below sag_curve.criterion), so every alpha up to the first failure is flown;
the G&CNet flies the same starts at the same sag. One JSON file per sag and controller under
<out>/sag/<dfbc|gcnet>/<sag>.json: an interrupted run goes on where it stopped.

Pure (no rclpy).
"""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from flight_analysis.intervals import wilson
from flight_bringup.lifetime import pool_worker_dies_with

from .robustness_flights import TRACK_CONTROLLERS, point_rng, track_start_states
from .verdicts import verdicts

#: alphas flown in one batch of the DFBC's ascending search (x starts vehicles)
ALPHA_BLOCK = 4
AXIS = "battery_sag"


def sag_path(out: Path, who: str, sag: float) -> Path:
    return out / "sag" / who / f"{sag:g}.json"


def _starts(sag: float, n: int, seed_set: int = 0) -> np.ndarray:
    from quad_model import load_params

    return track_start_states(n, load_params(), point_rng(seed_set, "sag_curve", sag))


def fly_dfbc_sag(sag: float, starts: int, alphas: list[float] | None = None, seed_set: int = 0) -> dict:
    """The DFBC with the side weight under ``sag`` % battery sag: every alpha (default
    sag_curve.alphas) ascending, ``starts`` starts each, until the first alpha whose finishing
    rate is below sag_curve.criterion -> per alpha flown: k of n finished, the Wilson interval,
    crashes; the first failing alpha (None: none up to the last)."""
    from dfbc_indi.controller import ROTOR_LIMITS
    from quad_model import load_params
    from quad_sim.gaps import BatchPlant

    from .robustness_flights import _dfbc_flights, _dfbc_judge, outcomes, with_side_weight

    rule = verdicts()
    alphas = list(rule.sag_curve.alphas.values() if alphas is None else alphas)
    p = load_params()
    lim = p.limits(ROTOR_LIMITS)
    plant = BatchPlant.from_overrides(with_side_weight(AXIS, sag), p, lim)
    x0 = _starts(sag, starts, seed_set)
    flown, first_fail, t0 = [], None, time.perf_counter()
    for i in range(0, len(alphas), ALPHA_BLOCK):
        block = alphas[i:i + ALPHA_BLOCK]
        every = [float(a) for a in block for _ in range(starts)]
        res, planned, st, spec = _dfbc_flights([plant] * len(every), every, np.tile(x0, (len(block), 1)))
        j = _dfbc_judge(res, planned, every, st.u_max, spec)
        for b, a in enumerate(block):
            sl = slice(b * starts, (b + 1) * starts)
            k = int(j["ok"][sl].sum())
            flown.append({"alpha": float(a), "k": k, "n": starts,
                          "interval": list(wilson(k, starts, rule.maps.confidence)),
                          "outcomes": outcomes(j["ok"][sl], j["crashed"][sl], j["top_fraction"][sl].max(axis=1)),
                          "at_limit_median": float(np.median(j["top_fraction"][sl].max(axis=1)))})
            if first_fail is None and k / starts < rule.sag_curve.criterion:
                first_fail = float(a)
        if first_fail is not None:
            break
    return {"who": "dfbc", "sag": float(sag), "starts": starts, "seed_set": seed_set, "alphas": flown,
            "first_failing_alpha": first_fail, "wall_s": round(time.perf_counter() - t0, 1)}


def fly_gcnet_sag(sags: list[float], starts: int, seed_set: int = 0) -> list[dict]:
    """The adaptive waypoint G&CNet with the side weight under each sag, ``starts`` starts each
    (the same as the DFBC's at that sag) -> per sag: k of n finished 4 laps, the interval."""
    from .robustness_flights import fly_track_points

    rule = verdicts()
    name = next(iter(TRACK_CONTROLLERS))
    pts = fly_track_points(name, [(AXIS, float(s)) for s in sags], starts, seed_set, weight=True,
                           rng_axis="sag_curve")
    return [{"who": "gcnet", "sag": float(p["value"]), "starts": starts, "seed_set": seed_set, "k": p["k"],
             "n": p["n"], "interval": list(wilson(p["k"], p["n"], rule.maps.confidence)), "outcomes": p["outcomes"],
             "lap_median_s": p["arrival_median_s"], "wall_s": p["wall_s"]} for p in pts]


def sag_sweep(out: Path, starts: int, jobs: int = 1, sags: list[float] | None = None, progress=print,
              alphas: list[float] | None = None) -> tuple[list[dict], list[dict]]:
    """Fly the sag curve's points not on disk yet (DFBC: one process per sag, ``jobs`` at a time;
    G&CNet: the sags left in one batch) -> (DFBC records, G&CNet records), by sag."""
    import concurrent.futures as cf
    import multiprocessing as mp

    from .robustness_points import write_json

    sags = list(verdicts().sag_curve.sag_percent.values() if sags is None else sags)

    def have(who: str, s: float) -> dict | None:
        f = sag_path(out, who, s)
        if f.is_file():
            r = json.loads(f.read_text())
            if r["starts"] == starts and (who == "gcnet" or alphas is None or
                                          [a["alpha"] for a in r["alphas"]] == alphas[:len(r["alphas"])]):
                return r
        return None

    t0 = time.monotonic()
    dfbc = {s: r for s in sags if (r := have("dfbc", s)) is not None}
    gcnet = {s: r for s in sags if (r := have("gcnet", s)) is not None}
    if dfbc or gcnet:
        progress(f"sag curve: {len(dfbc)} DFBC and {len(gcnet)} G&CNet sags recorded earlier")
    left = [s for s in sags if s not in gcnet]
    if left:
        for r in fly_gcnet_sag(left, starts):
            write_json(sag_path(out, "gcnet", r["sag"]), r)
            gcnet[r["sag"]] = r
        progress(f"G&CNet: {len(left)} sags flown ({time.monotonic() - t0:.0f} s in all)")

    def land(r: dict) -> None:
        write_json(sag_path(out, "dfbc", r["sag"]), r)
        dfbc[r["sag"]] = r
        last = r["alphas"][-1]
        progress(f"[{len(dfbc)}/{len(sags)}] DFBC sag {r['sag']:g} %: first failing alpha {r['first_failing_alpha']} "
                 f"({last['k']}/{last['n']} finished at {last['alpha']:g}; {time.monotonic() - t0:.0f} s in all)")

    todo = [s for s in sags if s not in dfbc]
    if jobs <= 1 or len(todo) <= 1:
        for s in todo:
            land(fly_dfbc_sag(s, starts, alphas))
    else:
        with cf.ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn"), initializer=pool_worker_dies_with,
                                    initargs=(os.getpid(),)) as pool:
            for fut in cf.as_completed([pool.submit(fly_dfbc_sag, s, starts, alphas) for s in todo]):
                land(fut.result())
    return [dfbc[s] for s in sags], [gcnet[s] for s in sags]


def load_sag(out: Path) -> dict[str, list[dict]]:
    """Every sag record under ``out`` by controller ('dfbc', 'gcnet'), sorted by sag."""
    return {who: sorted((json.loads(p.read_text()) for p in (out / "sag" / who).glob("*.json")),
                        key=lambda r: r["sag"]) for who in ("dfbc", "gcnet")}


def curve(sag: dict[str, list[dict]]) -> dict | None:
    """The sag curve's figures for the claims page (flight_analysis.experiment_reports.sag_claim_lines):
    the sags (those the DFBC and the G&CNet both flew), the DFBC's first failing alpha at each,
    and the G&CNet's first failing sag (its finishing rate below sag_curve.criterion)."""
    rule = verdicts().sag_curve
    g = {r["sag"]: r for r in sag.get("gcnet", [])}
    d = [r for r in sag.get("dfbc", []) if r["sag"] in g]
    if not d:
        return None
    sags = [r["sag"] for r in d]
    fail_g = next((s for s in sorted(g) if g[s]["k"] / g[s]["n"] < rule.criterion), None)
    return {"sags": sags, "step": float(np.min(np.diff(sags))) if len(sags) > 1 else rule.sag_percent.step,
            "starts": d[0]["starts"], "paper_first_failing_alpha": rule.paper_first_failing_alpha,
            "dfbc_first_failing_alpha": [r["first_failing_alpha"] for r in d], "gcnet_first_failing_sag": fail_g}
