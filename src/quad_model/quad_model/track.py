"""The experiments' track: one definition (config/track.yaml), read by the DFBC's planner and by
the scenarios whose G&CNet flies the track's corners. Pure (no rclpy).

``track_section()`` is the file's ``track`` mapping as written (corners [m, NED], laps,
total_time [s], start_yaw_deg, first_yaw_deg, yaw_step_deg); ``track_corners(offset)`` its
corners, each shifted by the matching row of ``offset``.
"""
from __future__ import annotations

import functools
from pathlib import Path

import yaml

from .config_files import find_config


class TrackError(ValueError):
    """The track file is missing or malformed (one line naming it)."""


def track_file() -> Path:
    return find_config("quad_model", "track.yaml", __file__, TrackError)


@functools.lru_cache(maxsize=1)
def _read() -> dict:
    path = track_file()
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise TrackError(f"cannot read the track {path}: {' '.join(str(exc).split())}") from None
    track = data.get("track") if isinstance(data, dict) else None
    corners = track.get("corners") if isinstance(track, dict) else None
    if not (isinstance(corners, list) and len(corners) >= 2
            and all(isinstance(c, list) and len(c) == 3 for c in corners)):
        raise TrackError(f"{path}: track.corners must be a list of at least two [x, y, z]")
    return track


def track_section() -> dict:
    """A copy of the track file's ``track`` mapping."""
    t = _read()
    return {**t, "corners": [list(c) for c in t["corners"]]}


def track_corners(offset: list | None = None) -> list[list[float]]:
    """(M, 3) [m, NED] the track's corners; ``offset`` (rows of [dx, dy, dz]) shifts the first ones."""
    corners = [[float(v) for v in c] for c in _read()["corners"]]
    for i, d in enumerate(offset or []):
        corners[i] = [a + b for a, b in zip(corners[i], d)]
    return corners
