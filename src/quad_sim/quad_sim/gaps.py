"""Reality-gap axes: each kind of difference between the controllers' model and the vehicle, defined
once, as scenario overrides of the plant (``overrides(value)``), which the ROS plant flies as any
scenario and ``BatchPlant.from_overrides`` turns into the batch simulator's plant. So a point of a
robustness map and its graph spot check fly the same plant.

Axes (value -> what changes in the plant only; the controllers keep the nominal model):

    kw           % change of the thrust coefficient                   model_scale kw
    tau          factor on the rotor time constant                    model_scale tau
    mass         % added mass, at the centre (no moment)              side_weight mass
    inertia      % change of Ix, Iy, Iz                               model_scale Ix, Iy, Iz
    drag         factor on the drag coefficients kx, ky, kz           model_scale kx, ky, kz
    moment       constant external roll moment [N m]                  constant_moment
    battery_sag  % of the model's w_max the rotors cannot reach       battery_sag
    cmd_delay    control ticks (2 ms) between a command and its action  cmd_delay_ticks (to 30 ms)
    sag_kw       pair: kw -v % and battery sag v %                      both
    tau_delay    pair: tau x(1 + v/2) and a command delay of v ticks    both
    latency      mocap latency, capture to release [ms]                 mocap latency
    noise        factor on every sensor and mocap noise std             the scenario's noise_scale

The last two act through the state estimator (``estimator=True``): they are flown in the
graph's loop with the EKF and the moment estimator (``flight_campaigns.estimated_loop``), not in
the batch simulator's true-state loop.

Pure (no rclpy).
"""
from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from typing import Callable

import numpy as np

from quad_model.params import VehicleParams, RotorLimits

from .config_check import checked_disturbances


@dataclass(frozen=True)
class Axis:
    """One gap axis: its values (in ``unit``), the nominal value, and the plant at a value."""

    name: str
    label: str
    unit: str
    values: tuple[float, ...]
    nominal: float
    overrides: Callable[[float], dict]
    estimator: bool = False

    def describe(self, value: float) -> str:
        return f"{self.label} {value:g} {self.unit}".strip()


@functools.lru_cache(maxsize=1)
def _mass() -> float:
    """kg, the vehicle's mass (bebop.yaml): the base of the added-mass axis."""
    from quad_model.params import load_params

    return load_params().mass


def _scale(keys: tuple[str, ...], factor: Callable[[float], float]) -> Callable[[float], dict]:
    return lambda v: {"disturbances": {"model_scale": {k: factor(v) for k in keys}}}


AXES: dict[str, Axis] = {a.name: a for a in (
    # every axis runs past the first failure of every controller (issue 28): the maps show edges
    Axis("kw", "thrust coefficient", "%", tuple(range(-40, 45, 5)), 0,
         _scale(("kw",), lambda v: 1.0 + v / 100.0)),
    Axis("tau", "rotor time constant x", "", (0.5, 0.75, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0), 1.0,
         _scale(("tau",), lambda v: float(v))),
    Axis("mass", "added mass", "%", tuple(range(0, 65, 5)), 0,
         lambda v: {"disturbances": {"side_weight": {"moment": [0.0, 0.0, 0.0], "mass": _mass() * v / 100.0}}}),
    Axis("inertia", "inertia", "%", tuple(range(-50, 60, 10)), 0,
         _scale(("Ix", "Iy", "Iz"), lambda v: 1.0 + v / 100.0)),
    Axis("drag", "drag coefficients x", "", (0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0), 1.0,
         _scale(("kx", "ky", "kz"), lambda v: max(float(v), 1e-9))),
    Axis("moment", "roll moment", "N m", (0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 0.06, 0.08, 0.10, 0.12, 0.15), 0.0,
         lambda v: {"disturbances": {"constant_moment": [float(v), 0.0, 0.0]}}),
    Axis("battery_sag", "w_max lowered by", "%", tuple(range(0, 45, 5)), 0,
         lambda v: {"disturbances": {"battery_sag": v / 100.0}}),
    # to 15 ticks = 30 ms
    Axis("cmd_delay", "command delay", "ticks of 2 ms", (0, 1, 2, 3, 4, 5, 6, 8, 10, 12, 15), 0,
         lambda v: {"disturbances": {"cmd_delay_ticks": int(v)}}),
    # chosen pairs, along their diagonal: weak rotors (thrust coefficient and top speed both short)
    Axis("sag_kw", "kw and w_max both lowered by", "%", tuple(range(0, 45, 5)), 0,
         lambda v: _pair(("kw", -v), ("battery_sag", v))),
    # a slow rotor behind a late command
    Axis("tau_delay", "tau x(1 + v/2) and command delay v ticks", "", (0, 1, 2, 3, 4, 5, 6), 0,
         lambda v: _pair(("tau", 1.0 + v / 2.0), ("cmd_delay", v))),
    # the nominal latency and noise are the graph's defaults (10 ms, x1), not a perfect sensor; the
    # latency cliff at 20 ms is the EKF's mocap_apply_delay (estimators.yaml): later poses are dropped
    Axis("latency", "mocap latency", "ms", (0, 10, 15, 18, 20, 22, 25, 30, 40, 60), 10,
         lambda v: {"mocap": {"latency": v / 1000.0}}, estimator=True),
    Axis("noise", "sensor noise x", "", (0.0, 1.0, 2.0, 3.0, 5.0, 8.0), 1.0,
         lambda v: {"noise_scale": float(v)}, estimator=True),
)}


def _pair(*parts: tuple[str, float]) -> dict:
    """The overrides of several axes at once (each at its own value), merged."""
    out: dict = {}
    for name, value in parts:
        for section, entries in AXES[name].overrides(value).items():
            sec = out.setdefault(section, {})
            for key, v in entries.items():
                sec[key] = {**sec[key], **v} if isinstance(v, dict) and key in sec else v
    return out


@dataclass(frozen=True)
class BatchPlant:
    """The batch simulator's side of a gap point. params: the plant's coefficients; force_scale
    (added mass); moment (3,) [N m] constant external moment; u_max: the largest command the
    rotors reach; cmd_delay_ticks: control ticks a command waits before acting.

    ``stack`` puts many points in one batch: every field then holds one value per vehicle
    (params' coefficients as (B,) arrays, which the dynamics broadcast), so a whole map flies in
    one run of the batch simulator, whose cost is per step, not per vehicle."""

    params: VehicleParams
    force_scale: float | np.ndarray
    moment: np.ndarray
    u_max: float | np.ndarray
    cmd_delay_ticks: int | np.ndarray

    @classmethod
    def stack(cls, plants: list["BatchPlant"], each: int) -> "BatchPlant":
        """``each`` vehicles of every plant, in order: (len(plants) * each) vehicles."""
        rep = (lambda vals: np.repeat(np.asarray(vals, dtype=float), each, axis=0))
        first = plants[0].params
        changed = {f.name: rep([getattr(pl.params, f.name) for pl in plants])
                   for f in dataclasses.fields(first)
                   if f.name != "rotor_limits" and any(getattr(pl.params, f.name) != getattr(first, f.name) for pl in plants)}
        return cls(dataclasses.replace(first, **changed), rep([pl.force_scale for pl in plants]),
                   rep([pl.moment for pl in plants]), rep([pl.u_max for pl in plants]),
                   rep([pl.cmd_delay_ticks for pl in plants]).astype(int))

    @classmethod
    def from_overrides(cls, overrides: dict, nominal: VehicleParams, limits: RotorLimits) -> "BatchPlant":
        """The plant of a scenario's ``disturbances`` overrides (what the ROS plant would fly)."""
        d = checked_disturbances((overrides or {}).get("disturbances"))
        extra = sorted(set(overrides or {}) - {"disturbances"})
        if extra:
            raise ValueError(f"gap overrides: only disturbances act in the batch simulator, not {extra}")
        return cls(d.plant_params(nominal), d.force_scale(nominal), d.constant_moment + d.weight_moment,
                   d.u_max(limits), d.cmd_delay_ticks)

    def command_path(self, batch: int) -> "CommandPath":
        return CommandPath(self, batch)

    def vehicle(self, b: int) -> VehicleParams:
        """The plant coefficients of vehicle b of a stacked plant (scalars)."""
        return dataclasses.replace(self.params, **{f.name: float(np.asarray(getattr(self.params, f.name)).ravel()[b])
                                                    for f in dataclasses.fields(self.params)
                                                    if np.ndim(getattr(self.params, f.name)) == 1})

    def unmodeled_moment(self, nominal: VehicleParams, x: np.ndarray) -> np.ndarray:
        """(B, 16) states -> (B, 3) [N m]: the moment the nominal model does not explain at these
        states, as the graph's moment estimator measures it (I_nominal dOmega/dt - M_model), with
        the plant's I dOmega/dt = M_plant + M_external: I_n / I_p (M_p + M_e) - M_n. Rotor
        accelerations are taken as zero (their term is small beside the others in hover)."""
        from quad_model.dynamics import model_moments

        w, vb, r = x[:, 12:16], _body_velocity(x), x[:, 11]
        wd = np.zeros_like(w)
        q = self.params
        ratio = nominal.inertia / np.stack(np.broadcast_arrays(q.Ix, q.Iy, q.Iz), axis=-1)
        return (ratio * (model_moments(w, wd, vb, r, self.params) + self.moment)
                - model_moments(w, wd, vb, r, nominal))


class CommandPath:
    """What happens to a batch of commands (B, 4) between the controller and the rotors under a
    gap: capped at the battery's u_max, and acting cmd_delay_ticks calls late (vehicle b acts on
    the command of cmd_delay_ticks[b] calls ago; the first one until there is such a command,
    as the ROS plant does). Call once per control tick."""

    def __init__(self, plant: BatchPlant, batch: int):
        self.u_max = np.reshape(plant.u_max, (-1, 1))
        self.delay = np.broadcast_to(np.asarray(plant.cmd_delay_ticks, dtype=int), (batch,))
        self.history: list[np.ndarray] = []
        self._rows = np.arange(batch)

    def __call__(self, u: np.ndarray) -> np.ndarray:
        u = np.minimum(u, self.u_max)
        if not self.delay.any():
            return u
        self.history.append(u)
        if len(self.history) > int(self.delay.max()) + 1:
            self.history.pop(0)
        h = np.stack(self.history)
        return h[np.maximum(len(self.history) - 1 - self.delay, 0), self._rows]



def _body_velocity(x: np.ndarray) -> np.ndarray:
    from quad_model.frames import rotation_matrix

    R = rotation_matrix(x[:, 6:9])
    return np.einsum("bji,bj->bi", R, x[:, 3:6])

