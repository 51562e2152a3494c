"""Estimator configuration: loaded from the one YAML file (config/estimators.yaml), validated.

That file is a ROS 2 params file (``<node>: ros__parameters: {...}``), so the same numbers are
the nodes' declared defaults, the pure cores' defaults and a ready ``--params-file``.
"""
from __future__ import annotations

import math
import os
from dataclasses import fields
from pathlib import Path
from typing import Any, Mapping

import yaml

from quad_model.config_files import find_config

CONFIG_FILE_NAME = "estimators.yaml"
EKF_SECTION = "ekf"
MOMENT_SECTION = "moment_estimator"


class ConfigError(ValueError):
    """An estimator config file or mapping is missing, malformed or holds a bad entry."""


def default_config_path() -> Path:
    """Where estimators.yaml is: the source tree, else an installed share/state_estimator/config."""
    return find_config("state_estimator", CONFIG_FILE_NAME, __file__, ConfigError)


def node_parameters(section: str, path: str | os.PathLike | None = None) -> dict[str, Any]:
    """The ``ros__parameters`` mapping of one node section (``ekf_node`` or ``moment_estimator``)."""
    file = Path(path) if path is not None else default_config_path()
    try:
        data = yaml.safe_load(file.read_text())
    except OSError as exc:
        raise ConfigError(f"cannot read estimator config {file}: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{file}: malformed YAML: {exc}") from None
    try:
        params = data[section]["ros__parameters"]
    except (KeyError, TypeError):
        raise ConfigError(f"{file}: no '{section}: ros__parameters:' mapping") from None
    if not isinstance(params, dict):
        raise ConfigError(f"{file}: '{section}.ros__parameters' must be a mapping")
    return dict(params)


def _typed(raw: Any, kind: type, key: str, source: str) -> Any:
    if kind is bool:
        if not isinstance(raw, bool):
            raise ConfigError(f"{source}: key {key!r} must be true or false, got {raw!r}")
        return raw
    if kind is int:
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise ConfigError(f"{source}: key {key!r} must be an integer, got {raw!r}")
        return raw
    # bool is an int subclass; "true" for a noise density is a typo, not 1.0
    if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not math.isfinite(raw):
        raise ConfigError(f"{source}: key {key!r} must be a finite number, got {raw!r}")
    return float(raw)


def dataclass_from_mapping(cls, data: Mapping[str, Any], source: str, **fixed: Any):
    """Build the config dataclass ``cls`` from a mapping; every field but ``fixed`` must be given once."""
    names = {f.name: f for f in fields(cls)}
    expected = set(names) - set(fixed)
    missing = sorted(expected - set(data))
    extra = sorted(set(data) - expected)
    if missing:
        raise ConfigError(f"{source}: missing key(s) {', '.join(map(repr, missing))}")
    if extra:
        raise ConfigError(f"{source}: unknown key(s) {', '.join(map(repr, extra))}")
    kinds = {"float": float, "int": int, "bool": bool}
    values = {}
    for k in expected:
        kind = names[k].type
        kind = kinds.get(kind, float) if isinstance(kind, str) else kind
        values[k] = _typed(data[k], kind, k, source)
    return cls(**values, **fixed)


def require_positive(obj: Any, *names: str) -> None:
    """Raise ConfigError unless every named attribute of ``obj`` is > 0."""
    for n in names:
        if not getattr(obj, n) > 0.0:
            raise ConfigError(f"{type(obj).__name__}.{n} must be positive, got {getattr(obj, n)}")
