"""The robustness maps' points on disk: one JSON file per point,
<out>/<controller>/<axis>/<value>.json, and what is read from them."""
from __future__ import annotations

import json
from pathlib import Path

from quad_sim.gaps import AXES

from .robustness_flights import CONTROLLERS, WEIGHT_CONTROLLER


def point_path(out: Path, controller: str, axis: str, value: float) -> Path:
    return out / controller / axis / f"{value:g}.json"


def write_json(path: Path, r: dict) -> None:
    """``r`` to ``path`` (folders made), whole or not at all: an interrupted sweep resumes."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(r, indent=1))
    tmp.replace(path)


def save_point(out: Path, r: dict) -> None:
    write_json(point_path(out, r["controller"], r["axis"], r["value"]), r)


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
