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
from typing import Annotated, Any

import numpy as np
from pydantic import Field, field_validator

from quad_model.params import BebopParams, RotorLimits
from quad_model.schema import SchemaError, Section, Vec3, closest, validate


#: a malformed scenario entry (one line naming the file and the key)
ConfigError = SchemaError

#: the bebop.yaml coefficients ``model_scale`` may scale (not the limits, gravity or the mass)
SCALABLE = tuple(sorted({f.name for f in dataclasses.fields(BebopParams)} - {"rotor_limits", "gravity", "mass"}))


class SideWeight(Section):
    """An added weight: its moment about the centre of mass and its mass."""

    moment: Vec3 = Field([0.0, 0.0, 0.0], description="N m, body frame (FRD), of the weight about the centre; each within +-1")
    mass: float = Field(0.0, ge=0.0, le=1.0, description="kg, of the weight (the paper's bumper weight: 0.04)")


class ForwardPitch(Section):
    """Unmodeled pitch moment in forward flight, My = -gain vBx |vBx|, low-passed."""

    gain: float = Field(0.0, ge=-1.0, le=1.0, description="N m s^2/m^2, pitch moment per squared forward speed")
    cutoff_hz: float = Field(1.0, gt=0.0, le=100.0, description="Hz, first-order low-pass of that moment")


class Disturbances(Section):
    """The reality gap: what the plant has that the controllers' model lacks (all optional)."""

    constant_moment: Vec3 = Field([0.0, 0.0, 0.0], description="N m, body frame, always acting; each within +-1")
    side_weight: SideWeight = Field(SideWeight(), description="an added weight")
    forward_pitch: ForwardPitch = Field(ForwardPitch(), description="pitch moment in forward flight")
    model_scale: dict[str, Annotated[float, Field(gt=0.0, le=10.0)]] = Field(
        {}, description=f"factors in (0, 10] on bebop.yaml coefficients in the plant only; keys: {', '.join(SCALABLE)}")
    battery_sag: float = Field(0.0, ge=0.0, lt=1.0, description="fraction of the model's w_max the rotors cannot reach")
    cmd_delay_ticks: int = Field(0, ge=0, le=100, description="control ticks between a command and its action")

    @field_validator("constant_moment", "side_weight", mode="after")
    @classmethod
    def _bounded(cls, v):
        moment = v if isinstance(v, list) else v.moment
        if any(abs(m) > 1.0 for m in moment):
            raise ValueError("moments must lie within +-1 N m (the Bebop's own authority is ~0.1 N m)")
        return v

    @field_validator("model_scale", mode="after")
    @classmethod
    def _scalable(cls, v: dict[str, float]) -> dict[str, float]:
        for k in v:
            if k not in SCALABLE:
                raise ValueError(f"{k!r} is not a scalable bebop.yaml coefficient; {closest(k, list(SCALABLE))}")
        return v

    def config(self) -> "DisturbanceConfig":
        """The plant core's form of this section."""
        return DisturbanceConfig(
            constant_moment=np.array(self.constant_moment), weight_moment=np.array(self.side_weight.moment),
            weight_mass=self.side_weight.mass, forward_pitch_gain=self.forward_pitch.gain,
            forward_pitch_cutoff_hz=self.forward_pitch.cutoff_hz, model_scale=dict(self.model_scale),
            battery_sag=self.battery_sag, cmd_delay_ticks=self.cmd_delay_ticks)


#: the defaults of every disturbance (the plant node's parameters take theirs from here)
NONE = Disturbances()


@dataclass(frozen=True)
class DisturbanceConfig:
    """The plant core's disturbances (validated by :class:`Disturbances`)."""

    constant_moment: np.ndarray = field(default_factory=lambda: np.zeros(3))
    weight_moment: np.ndarray = field(default_factory=lambda: np.zeros(3))
    weight_mass: float = 0.0
    forward_pitch_gain: float = 0.0
    forward_pitch_cutoff_hz: float = NONE.forward_pitch.cutoff_hz
    model_scale: dict = field(default_factory=dict)
    battery_sag: float = 0.0
    cmd_delay_ticks: int = 0

    @classmethod
    def from_mapping(cls, data: Any, key: str = "disturbances", source: str = "scenario") -> "DisturbanceConfig":
        """A scenario's ``disturbances`` mapping (None: none) -> the validated configuration."""
        return validate(Disturbances, data, source, key).config()

    def plant_params(self, nominal: BebopParams) -> BebopParams:
        """The plant's own parameter set: the nominal one with model_scale factors applied."""
        unknown = sorted(set(self.model_scale) - set(SCALABLE))
        if unknown:
            raise ConfigError(f"disturbances.model_scale: {unknown[0]!r} is not a scalable bebop.yaml key; "
                              f"known: {', '.join(SCALABLE)}")
        return dataclasses.replace(nominal, **{k: getattr(nominal, k) * s for k, s in self.model_scale.items()})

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
