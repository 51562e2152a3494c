"""The robustness maps' points on disk: one JSON file per point and seed set,
<out>/<controller>/<axis>/<value>.set<k>.json, and what is read from them: the seed sets pooled
into one rate with its Wilson interval (``pooled``), and the tolerated range (``tolerated``)."""
from __future__ import annotations

import json
from pathlib import Path

from flight_analysis.intervals import wilson
from quad_sim.gaps import AXES

from .robustness_flights import CONTROLLERS, OUTCOMES, WEIGHT_CONTROLLER


def point_path(out: Path, controller: str, axis: str, value: float, seed_set: int = 0) -> Path:
    return out / controller / axis / f"{value:g}.set{seed_set}.json"


def write_json(path: Path, r: dict) -> None:
    """``r`` to ``path`` (folders made), whole or not at all: an interrupted sweep resumes."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(r, indent=1))
    tmp.replace(path)


def save_point(out: Path, r: dict) -> None:
    write_json(point_path(out, r["controller"], r["axis"], r["value"], r.get("seed_set", 0)), r)


def load_points(out: Path) -> list[dict]:
    """Every point record under ``out`` (<controller>/<axis>/<value>.set<k>.json; spot checks and
    their bags live beside them)."""
    return [json.loads(p.read_text()) for c in (*CONTROLLERS, WEIGHT_CONTROLLER)
            for p in sorted((out / c).glob("*/*.set*.json"))]


def pooled(points: list[dict], confidence: float = 0.95) -> list[dict]:
    """The records of every seed set of a point -> one record per (controller, axis, value):
    k and n summed, ``success`` = k / n, ``interval`` its Wilson interval, ``set_rates`` each seed
    set's rate (their spread), ``outcomes`` summed; the other figures from seed set 0 (the
    lowest present)."""
    groups: dict[tuple, list[dict]] = {}
    for p in points:
        if "k" in p:
            groups.setdefault((p["controller"], p["axis"], p["value"]), []).append(p)
    out = []
    for recs in groups.values():
        recs = sorted(recs, key=lambda r: r.get("seed_set", 0))
        k, n = sum(r["k"] for r in recs), sum(r["n"] for r in recs)
        merged = dict(recs[0])
        merged.update(k=k, n=n, success=k / n, interval=list(wilson(k, n, confidence)),
                      set_rates=[r["k"] / r["n"] for r in recs], seed_sets=[r.get("seed_set", 0) for r in recs],
                      crashes=sum(r["crashes"] for r in recs),
                      outcomes={o: sum(r["outcomes"].get(o, 0) for r in recs) for o in OUTCOMES})
        merged.pop("seed_set", None)
        out.append(merged)
    return out


def tolerated(points: list[dict], controller: str, axis: str, criterion: float = 0.9) -> tuple[float, float] | None:
    """The contiguous range of values around the nominal whose success rate's interval lies above
    ``criterion`` (its lower end >= criterion); ``points``: pooled records (``pooled``); a record
    without an interval (n draws unknown) counts by its rate."""
    a = AXES[axis]
    by_v = {p["value"]: (p["interval"][0] if "interval" in p else p["success"])
            for p in points if p["controller"] == controller and p["axis"] == axis}
    vals = sorted(by_v)
    if a.nominal not in by_v or by_v[a.nominal] < criterion:
        return None
    i = vals.index(a.nominal)
    lo = hi = i
    while lo > 0 and by_v[vals[lo - 1]] >= criterion:
        lo -= 1
    while hi < len(vals) - 1 and by_v[vals[hi + 1]] >= criterion:
        hi += 1
    return vals[lo], vals[hi]


def crossings(points: list[dict], controller: str, axis: str, criterion: float = 0.9) -> list[float]:
    """The map's edge points: the values next to where the pooled rate crosses ``criterion``
    (of each adjacent pair with one rate at or above it and the other below, both values)."""
    by_v = sorted((p["value"], p["success"]) for p in points if p["controller"] == controller and p["axis"] == axis)
    edge: list[float] = []
    for (v0, s0), (v1, s1) in zip(by_v, by_v[1:]):
        if (s0 >= criterion) != (s1 >= criterion):
            edge += [v for v in (v0, v1) if v not in edge]
    return edge
