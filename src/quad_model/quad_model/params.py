"""Bebop model parameters: loaded from the one YAML file, validated, immutable.

The numbers live only in ``config/bebop.yaml`` (SPEC section 1). ``load_params()`` finds that
file in the source tree, in an installed ``share/quad_model/config`` or at a given path.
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

PARAMS_FILE_NAME = "bebop.yaml"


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
class BebopParams:
    """Identified Bebop 1 coefficients; all k's act on rotor speeds in rpm (SPEC section 1)."""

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

    @property
    def inertia(self):
        """Diagonal inertia as a (3,) numpy array [kg m^2]."""
        import numpy as np

        return np.array([self.Ix, self.Iy, self.Iz])

    def limits(self, name: str) -> RotorLimits:
        """Rotor limits of a named problem ('hover' or 'waypoint')."""
        try:
            return self.rotor_limits[name]
        except KeyError:
            raise ParameterError(
                f"no rotor limits named {name!r}; known: {sorted(self.rotor_limits)}"
            ) from None


_SCALAR_KEYS = tuple(f.name for f in fields(BebopParams) if f.name != "rotor_limits")
_POSITIVE_KEYS = ("gravity", "kx", "ky", "kw", "kz", "kh", "Ix", "Iy", "Iz", "kp", "kq",
                  "kr1", "kr2", "krr", "tau", "mass")


def default_params_path() -> Path:
    """Where bebop.yaml is: the source tree, else an installed share/quad_model/config."""
    return find_config("quad_model", PARAMS_FILE_NAME, __file__, ParameterError)


def _number(raw: Any, key: str, source: str) -> float:
    # bool is an int subclass in Python; "true" for a coefficient is a typo, not 1.0
    if isinstance(raw, bool) or not isinstance(raw, (int, float)):
        raise ParameterError(f"{source}: key {key!r} must be a number, got {raw!r}")
    value = float(raw)
    if not math.isfinite(value):
        raise ParameterError(f"{source}: key {key!r} must be finite, got {raw!r}")
    return value


def params_from_mapping(data: Any, source: str = "<mapping>") -> BebopParams:
    """Validate a parsed YAML mapping into BebopParams; errors name the source and key."""
    if not isinstance(data, dict):
        raise ParameterError(f"{source}: top level must be a mapping of parameter names, got {type(data).__name__}")
    expected = set(_SCALAR_KEYS) | {"rotor_limits"}
    missing = sorted(expected - set(data))
    extra = sorted(set(data) - expected)
    if missing:
        raise ParameterError(f"{source}: missing key(s) {', '.join(map(repr, missing))}")
    if extra:
        raise ParameterError(f"{source}: unknown key(s) {', '.join(map(repr, extra))}")
    values = {key: _number(data[key], key, source) for key in _SCALAR_KEYS}
    for key in _POSITIVE_KEYS:
        if values[key] <= 0.0:
            raise ParameterError(f"{source}: key {key!r} must be positive, got {values[key]}")
    raw_limits = data["rotor_limits"]
    if not isinstance(raw_limits, dict) or not raw_limits:
        raise ParameterError(f"{source}: key 'rotor_limits' must map names to [w_min, w_max]")
    limits = {}
    for name, pair in raw_limits.items():
        key = f"rotor_limits.{name}"
        if not isinstance(pair, (list, tuple)) or len(pair) != 2:
            raise ParameterError(f"{source}: key {key!r} must be [w_min, w_max], got {pair!r}")
        lo, hi = (_number(v, key, source) for v in pair)
        try:
            limits[str(name)] = RotorLimits(lo, hi)
        except ParameterError as exc:
            raise ParameterError(f"{source}: key {key!r}: {exc}") from None
    return BebopParams(**values, rotor_limits=MappingProxyType(limits))


def load_params(path: str | os.PathLike | None = None) -> BebopParams:
    """Load and validate a parameter file (default: the project's bebop.yaml)."""
    file = Path(path) if path is not None else default_params_path()
    if path is None:
        return _load_default(str(file))
    return _load_file(file)


@lru_cache(maxsize=4)
def _load_default(file: str) -> BebopParams:
    return _load_file(Path(file))


def _load_file(file: Path) -> BebopParams:
    try:
        text = file.read_text()
    except OSError as exc:
        raise ParameterError(f"cannot read parameter file {file}: {exc.strerror}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ParameterError(f"{file}: malformed YAML: {exc}") from None
    return params_from_mapping(data, str(file))
