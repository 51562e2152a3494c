"""Vehicle model parameters: loaded from one vehicle file, validated, immutable.

The numbers live only in ``config/vehicles/<name>.yaml`` (SPEC section 1; the schema is
:class:`quad_model.vehicle.VehicleFile`). ``load_params()`` loads the Bebop's, ``load_params(vehicle=
"crazyflie")`` another shipped vehicle's, ``load_params(path)`` any file; each is found in the source
tree or in an installed ``share/quad_model/config/vehicles``.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, fields
from functools import lru_cache
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

import yaml

from .config_files import find_config

#: the vehicle of ``load_params()`` without arguments
DEFAULT_VEHICLE = "bebop"
#: where vehicle files are, below a package's config/
VEHICLES_DIR = "vehicles"


class ParameterError(ValueError):
    """A parameter file is missing, malformed or holds a bad entry (the message names it)."""


@dataclass(frozen=True)
class RotorLimits:
    """Rotor speed range [rpm] that maps the normalized command u in [0, 1]."""

    w_min: float
    w_max: float

    def __post_init__(self) -> None:
        if not (0.0 <= self.w_min < self.w_max and math.isfinite(self.w_max)):
            raise ParameterError(f"rotor limits need 0 <= w_min < w_max, got {self.w_min}..{self.w_max}")

    def to_rpm(self, u):
        """Normalized command u (any shape, in [0, 1]) -> steady-state rotor speed [rpm]."""
        return self.w_min + (self.w_max - self.w_min) * u

    def to_u(self, w):
        """Rotor speed [rpm] (any shape) -> normalized command."""
        return (w - self.w_min) / (self.w_max - self.w_min)


@dataclass(frozen=True)
class VehicleParams:
    """One vehicle's model coefficients; all k's act on rotor speeds in rpm (SPEC section 1).

    ``name`` and ``content_hash`` say which vehicle file they came from (a ``dataclasses.replace``d
    copy, e.g. the plant's disturbed coefficients, keeps them: a disturbance changes the plant, not
    the vehicle a model is made for)."""

    gravity: float
    kx: float
    ky: float
    kw: float
    kz: float
    kh: float
    Ix: float
    Iy: float
    Iz: float
    kp: float
    kpv: float
    kq: float
    kqv: float
    kr1: float
    kr2: float
    krr: float
    tau: float
    mass: float
    rotor_limits: Mapping[str, RotorLimits]
    name: str = "unnamed"
    content_hash: str = ""

    @property
    def inertia(self):
        """Diagonal inertia as a (3,) numpy array [kg m^2]."""
        import numpy as np

        return np.array([self.Ix, self.Iy, self.Iz])

    def __reduce__(self):
        # picklable (worker processes, Dask): the read-only limits mapping travels as a dict
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        values["rotor_limits"] = dict(self.rotor_limits)
        return _rebuild, (values,)

    def limits(self, name: str) -> RotorLimits:
        """Rotor limits of a named problem ('hover' or 'waypoint')."""
        try:
            return self.rotor_limits[name]
        except KeyError:
            raise ParameterError(
                f"no rotor limits named {name!r}; known: {sorted(self.rotor_limits)}"
            ) from None


def _rebuild(values: dict) -> VehicleParams:
    return VehicleParams(**{**values, "rotor_limits": MappingProxyType(values["rotor_limits"])})


#: the model's numbers (every field but the limits and the vehicle's identity)
_SCALAR_KEYS = tuple(f.name for f in fields(VehicleParams) if f.name not in ("rotor_limits", "name", "content_hash"))


def vehicles_dir() -> Path:
    """The folder of the shipped vehicle files (the source tree's, else an installed one)."""
    return vehicle_path(DEFAULT_VEHICLE).parent


def vehicle_names() -> list[str]:
    """The shipped vehicles, by name (the stems of config/vehicles/*.yaml)."""
    return sorted(p.stem for p in vehicles_dir().glob("*.yaml"))


def vehicle_path(name: str) -> Path:
    """The file of the shipped vehicle ``name``; an unknown name is refused with the closest one."""
    if not isinstance(name, str) or not name or "/" in name or name.startswith("."):
        raise ParameterError(f"vehicle: not a vehicle name, got {name!r}")
    try:
        return find_config("quad_model", f"{VEHICLES_DIR}/{name}.yaml", __file__, ParameterError)
    except ParameterError:
        if name == DEFAULT_VEHICLE:
            raise
        from .schema import closest

        known = vehicle_names()
        raise ParameterError(f"vehicle: no vehicle named {name!r}; {closest(name, known)} "
                             f"(shipped: {', '.join(known)})") from None


def default_params_path() -> Path:
    """Where the default vehicle's file (config/vehicles/bebop.yaml) is."""
    return vehicle_path(DEFAULT_VEHICLE)


def params_from_mapping(data: Any, source: str = "<mapping>") -> VehicleParams:
    """Validate a parsed vehicle file into VehicleParams; errors are one line naming the source,
    the key path and the value (quad_model.vehicle.VehicleFile)."""
    from .schema import validate
    from .vehicle import VehicleFile, content_hash

    if not isinstance(data, dict):
        raise ParameterError(f"{source}: top level must be a mapping of parameter names, got {type(data).__name__}")
    vf = validate(VehicleFile, data, source, error=ParameterError)
    limits = {str(k): RotorLimits(float(lo), float(hi)) for k, (lo, hi) in vf.rotor_limits.items()}
    return VehicleParams(**{k: float(getattr(vf, k)) for k in _SCALAR_KEYS},
                         rotor_limits=MappingProxyType(limits), name=vf.name, content_hash=content_hash(vf))


def load_params(path: str | os.PathLike | None = None, vehicle: str | None = None) -> VehicleParams:
    """Load and validate a vehicle file: ``path``, else the shipped vehicle ``vehicle``, else the
    Bebop (config/vehicles/bebop.yaml). A shipped vehicle's file must carry its own name."""
    if path is not None and vehicle is not None:
        raise ParameterError(f"load_params: give a path or a vehicle name, not both ({path}, {vehicle!r})")
    if path is not None:
        return _load_file(Path(path))
    name = DEFAULT_VEHICLE if vehicle is None else vehicle
    return _load_shipped(name, str(vehicle_path(name)))


@lru_cache(maxsize=8)
def _load_shipped(name: str, file: str) -> VehicleParams:
    p = _load_file(Path(file))
    if p.name != name:
        raise ParameterError(f"{file}: name: the file of vehicle {name!r} names itself {p.name!r}")
    return p


def _load_file(file: Path) -> VehicleParams:
    try:
        text = file.read_text()
    except OSError as exc:
        raise ParameterError(f"cannot read parameter file {file}: {exc.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ParameterError(f"{file}: malformed YAML: {' '.join(str(exc).split())}") from None
    return params_from_mapping(data, str(file))
