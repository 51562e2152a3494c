"""Disturbances that open the reality gap between the plant and the controllers' model.

Configured from a scenario's ``plant.disturbances`` mapping (all optional):

    constant_moment: [Mx, My, Mz]          # N m, body frame
    side_weight: {moment: [-0.06, 0, 0], mass: 0.04}   # N m and kg: the paper's bumper weight
    forward_pitch: {gain: 0.004, cutoff_hz: 1.0}        # unmodeled pitch moment in forward flight
    model_scale: {kw: 0.97, tau: 1.2}      # rotor-model mismatch: factors on bebop.yaml entries
    battery_sag: 0.1                       # the rotors reach only (1 - sag) of the model's w_max
    cmd_delay_ticks: 2                     # commands act this many control ticks late

The forward-flight pitch moment is My = -gain * vBx * |vBx| [N m] (vBx in m/s), passed through a
first-order low-pass: low-frequency and mostly negative in forward flight, so a nominal network
pitches down (dives) and overshoots as in the paper's flights.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quad_model.params import BebopParams, RotorLimits


class ConfigError(ValueError):
    """A scenario entry is malformed; the message names the key."""


def _vec3(raw: Any, key: str) -> np.ndarray:
    arr = np.asarray(raw, dtype=float) if isinstance(raw, (list, tuple)) else None
    if arr is None or arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ConfigError(f"{key} must be a list of 3 finite numbers, got {raw!r}")
    return arr


def _num(raw: Any, key: str, positive: bool = False) -> float:
    if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not math.isfinite(raw):
        raise ConfigError(f"{key} must be a finite number, got {raw!r}")
    if positive and raw <= 0:
        raise ConfigError(f"{key} must be positive, got {raw!r}")
    return float(raw)


def _check_keys(data: Any, key: str, allowed: set[str]) -> dict:
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{key} must be a mapping, got {type(data).__name__}")
    extra = sorted(set(data) - allowed)
    if extra:
        raise ConfigError(f"{key}: unknown key(s) {', '.join(map(repr, extra))}; allowed: {sorted(allowed)}")
    return data


@dataclass(frozen=True)
class DisturbanceConfig:
    """Validated disturbances; see the module docstring for the YAML form."""

    constant_moment: np.ndarray = field(default_factory=lambda: np.zeros(3))
    weight_moment: np.ndarray = field(default_factory=lambda: np.zeros(3))
    weight_mass: float = 0.0
    forward_pitch_gain: float = 0.0
    forward_pitch_cutoff_hz: float = 1.0
    model_scale: dict = field(default_factory=dict)
    battery_sag: float = 0.0
    cmd_delay_ticks: int = 0

    @classmethod
    def from_mapping(cls, data: Any, key: str = "disturbances") -> "DisturbanceConfig":
        d = _check_keys(data, key, {"constant_moment", "side_weight", "forward_pitch", "model_scale",
                                    "battery_sag", "cmd_delay_ticks"})
        kw: dict[str, Any] = {}
        if "constant_moment" in d:
            kw["constant_moment"] = _vec3(d["constant_moment"], f"{key}.constant_moment")
        if "side_weight" in d:
            sw = _check_keys(d["side_weight"], f"{key}.side_weight", {"moment", "mass"})
            kw["weight_moment"] = _vec3(sw.get("moment", [0, 0, 0]), f"{key}.side_weight.moment")
            kw["weight_mass"] = _num(sw.get("mass", 0.0), f"{key}.side_weight.mass")
            if kw["weight_mass"] < 0:
                raise ConfigError(f"{key}.side_weight.mass must be >= 0")
        if "forward_pitch" in d:
            fp = _check_keys(d["forward_pitch"], f"{key}.forward_pitch", {"gain", "cutoff_hz"})
            kw["forward_pitch_gain"] = _num(fp.get("gain", 0.0), f"{key}.forward_pitch.gain")
            kw["forward_pitch_cutoff_hz"] = _num(fp.get("cutoff_hz", 1.0), f"{key}.forward_pitch.cutoff_hz", True)
        if "model_scale" in d:
            ms = d["model_scale"]
            if not isinstance(ms, dict):
                raise ConfigError(f"{key}.model_scale must map bebop.yaml keys to factors")
            kw["model_scale"] = {str(k): _num(v, f"{key}.model_scale.{k}", True) for k, v in ms.items()}
        if "battery_sag" in d:
            kw["battery_sag"] = _num(d["battery_sag"], f"{key}.battery_sag")
            if not 0.0 <= kw["battery_sag"] < 1.0:
                raise ConfigError(f"{key}.battery_sag must lie in [0, 1), got {kw['battery_sag']}")
        if "cmd_delay_ticks" in d:
            n = d["cmd_delay_ticks"]
            if isinstance(n, bool) or not isinstance(n, int) or n < 0:
                raise ConfigError(f"{key}.cmd_delay_ticks must be a non-negative integer, got {n!r}")
            kw["cmd_delay_ticks"] = n
        return cls(**kw)

    def plant_params(self, nominal: BebopParams) -> BebopParams:
        """The plant's own parameter set: the nominal one with model_scale factors applied."""
        names = {f.name for f in dataclasses.fields(BebopParams)} - {"rotor_limits", "gravity", "mass"}
        changes = {}
        for k, s in self.model_scale.items():
            if k not in names:
                raise ConfigError(f"disturbances.model_scale: {k!r} is not a scalable bebop.yaml key; known: {sorted(names)}")
            changes[k] = getattr(nominal, k) * s
        return dataclasses.replace(nominal, **changes)

    def u_max(self, limits: RotorLimits) -> float:
        """The largest normalized command the rotors reach with the battery sag (1 without)."""
        return float(limits.to_u(limits.w_max * (1.0 - self.battery_sag))) if self.battery_sag else 1.0

    def force_scale(self, nominal: BebopParams) -> float:
        """Specific-force factor of the added mass: m / (m + m_weight)."""
        return nominal.mass / (nominal.mass + self.weight_mass)


class DisturbanceState:
    """Time-varying part of the disturbances for one vehicle (the filtered pitch moment)."""

    def __init__(self, cfg: DisturbanceConfig):
        self.cfg = cfg
        self._pitch = 0.0

    def moment(self, vb_x: float, dt: float) -> np.ndarray:
        """External moment [N m] (3,) for this step, given the body forward speed [m/s]."""
        c = self.cfg
        m = c.constant_moment + c.weight_moment
        if c.forward_pitch_gain:
            raw = -c.forward_pitch_gain * vb_x * abs(vb_x)
            a = 1.0 - math.exp(-2.0 * math.pi * c.forward_pitch_cutoff_hz * dt)
            self._pitch += a * (raw - self._pitch)
            m = m + np.array([0.0, self._pitch, 0.0])
        return m
