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

import numpy as np

from quad_model.params import VehicleParams, RotorLimits


class PlantConfigError(ValueError):
    """A malformed scenario entry or plant parameter (one line naming the file and the key)."""


#: the bebop.yaml coefficients ``model_scale`` may scale (not the limits, gravity or the mass)
SCALABLE = tuple(sorted({f.name for f in dataclasses.fields(VehicleParams)}
                         - {"rotor_limits", "gravity", "mass", "name", "content_hash"}))


@dataclass(frozen=True)
class DisturbanceConfig:
    """The plant core's disturbances, and the defaults of every disturbance: the scenario schema
    (quad_sim.sections.Disturbances) and the plant node's parameters take theirs from here."""

    constant_moment: np.ndarray = field(default_factory=lambda: np.zeros(3))
    weight_moment: np.ndarray = field(default_factory=lambda: np.zeros(3))
    weight_mass: float = 0.0
    forward_pitch_gain: float = 0.0
    forward_pitch_cutoff_hz: float = 1.0
    model_scale: dict = field(default_factory=dict)
    battery_sag: float = 0.0
    cmd_delay_ticks: int = 0

    def plant_params(self, nominal: VehicleParams) -> VehicleParams:
        """The plant's own parameter set: the nominal one with model_scale factors applied."""
        unknown = sorted(set(self.model_scale) - set(SCALABLE))
        if unknown:
            raise PlantConfigError(f"disturbances.model_scale: {unknown[0]!r} is not a scalable bebop.yaml key; "
                              f"known: {', '.join(SCALABLE)}")
        return dataclasses.replace(nominal, **{k: getattr(nominal, k) * s for k, s in self.model_scale.items()})

    def u_max(self, limits: RotorLimits) -> float:
        """The largest normalized command the rotors reach with the battery sag (1 without)."""
        return float(limits.to_u(limits.w_max * (1.0 - self.battery_sag))) if self.battery_sag else 1.0

    def force_scale(self, nominal: VehicleParams) -> float:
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
