"""A scenario's plant sections checked by their typed schema (quad_sim.sections) -> the pure cores'
configurations. pydantic is imported on first use only: the node processes that the launcher
hands checked parameters (``schema_checked``) never load it.

Each raises PlantConfigError naming the file and the key path (quad_model.schema.validate).
"""
from __future__ import annotations

from typing import Any

from .disturbances import DisturbanceConfig, PlantConfigError
from .mocap import MocapConfig
from .sensors import SensorConfig


def _checked(section: str, data: Any, source: str, key: str):
    from quad_model.schema import SchemaError, validate

    from . import sections

    try:
        return validate(getattr(sections, section), data, source, key).config()
    except SchemaError as exc:
        raise PlantConfigError(str(exc)) from None


def checked_disturbances(data: Any, key: str = "disturbances", source: str = "scenario") -> DisturbanceConfig:
    """A scenario's ``disturbances`` mapping (None: none) -> the validated configuration."""
    return _checked("Disturbances", data, source, key)


def checked_mocap(data: Any, key: str = "mocap", source: str = "scenario") -> MocapConfig:
    """A scenario's ``mocap`` mapping (None: the defaults) -> the validated configuration."""
    return _checked("Mocap", data, source, key)


def checked_sensors(data: Any, key: str = "sensors", source: str = "scenario") -> SensorConfig:
    """A scenario's ``sensors`` mapping (None: perfect sensing) -> the validated configuration."""
    return _checked("Sensors", data, source, key)
