"""The vehicle file: one quadrotor's coefficients of the SPEC section 1 model, as a typed schema.

``config/vehicles/<name>.yaml`` holds every model coefficient, the inertia, the rotor-limit sets,
tau and the mass of one vehicle (units and sources in its comments; docs/model.md, "Your own
quadrotor: the vehicle file"). :class:`VehicleFile` validates it on the project's strict base
(:mod:`quad_model.schema`): an unknown key is refused with the closest valid name, nothing is
coerced, every number is finite and in its range; each problem is one line naming the file, the
key path and the value. :func:`content_hash` identifies what a file says, not how it is written.
"""
from __future__ import annotations

import hashlib
import json
from typing import Annotated, Any

from pydantic import Field, model_validator

from .schema import Section

#: a rotor-limit set: [w_min, w_max] in rpm
RpmPair = Annotated[list[Annotated[float, Field(ge=0.0)]], Field(min_length=2, max_length=2)]
#: a vehicle's name: its file's stem, and what a model's metadata names
NAME_PATTERN = r"^[a-z][a-z0-9_]*$"

_POS = dict(gt=0.0)
_NONNEG = dict(ge=0.0)


class VehicleFile(Section):
    """One vehicle file (all k's act on rotor speeds in rpm; forces are mass-normalized)."""

    name: str = Field(pattern=NAME_PATTERN, description="the vehicle's name: the file's stem")
    description: str = Field("", description="what the vehicle is and where its numbers come from")
    gravity: float = Field(**_POS, description="m/s^2, NED +z")
    kx: float = Field(**_NONNEG, description="1/(rpm s): body-x drag per summed rotor speed")
    ky: float = Field(**_NONNEG, description="1/(rpm s): body-y drag per summed rotor speed")
    kw: float = Field(**_POS, description="m/(s^2 rpm^2): thrust")
    kz: float = Field(**_NONNEG, description="1/(rpm s): vertical drag")
    kh: float = Field(**_NONNEG, description="1/m: lift from horizontal speed (0: not modeled)")
    Ix: float = Field(**_POS, description="kg m^2")
    Iy: float = Field(**_POS, description="kg m^2")
    Iz: float = Field(**_POS, description="kg m^2")
    kp: float = Field(**_POS, description="N m / rpm^2: roll moment")
    kpv: float = Field(description="N m s / m: roll moment from body vy (any sign)")
    kq: float = Field(**_POS, description="N m / rpm^2: pitch moment")
    kqv: float = Field(description="N m s / m: pitch moment from body vx (any sign)")
    kr1: float = Field(**_POS, description="N m / rpm: yaw moment from rotor speed")
    kr2: float = Field(**_NONNEG, description="N m s / rpm: yaw moment from rotor acceleration")
    krr: float = Field(**_NONNEG, description="N m s: yaw-rate damping")
    tau: float = Field(**_POS, description="s: first-order rotor time constant")
    mass: float = Field(**_POS, description="kg: not in the mass-normalized model; scales an added weight")
    arm_length: float | None = Field(None, gt=0.0, description="m, centre to rotor axis: documentation "
                                     "of a derivation (the k's hold it already)")
    rotor_limits: dict[str, RpmPair] = Field(min_length=1, description="rpm: named [w_min, w_max] sets "
                                             "(hover, waypoint)")

    @model_validator(mode="after")
    def _limits_ordered(self) -> "VehicleFile":
        for key, (lo, hi) in self.rotor_limits.items():
            if not lo < hi:
                raise ValueError(f"rotor_limits.{key}: needs w_min < w_max, got [{lo}, {hi}]")
        return self


#: the keys whose values define the vehicle (the description is prose)
_IDENTITY_EXCLUDED = frozenset({"description"})


def canonical_content(vf: VehicleFile) -> str:
    """The file's content as one canonical JSON text (sorted keys, floats as Python writes them)."""
    data: dict[str, Any] = {k: v for k, v in vf.model_dump().items() if k not in _IDENTITY_EXCLUDED}
    return json.dumps(data, sort_keys=True, separators=(",", ":"), allow_nan=False)


def content_hash(vf: VehicleFile) -> str:
    """First 12 hex digits of the sha256 of :func:`canonical_content`: comments, spacing, key order
    and the description do not change it; any coefficient, limit or the name does."""
    return hashlib.sha256(canonical_content(vf).encode()).hexdigest()[:12]
