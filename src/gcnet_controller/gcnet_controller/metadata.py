"""What a G&CNet model's metadata must say, and the checks every backend and the C export make of
it: the keys of REQUIRED_METADATA, the variant's inputs in SPEC order and units, one input and one
output tensor, the rotor limits and the vehicle it was made for. Pure (no onnxruntime here).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping

from quad_model import RotorLimits, VehicleParams
from quad_model.state import M_EXT_NAMES, M_EXT_UNITS, NX, NX_ADAPTIVE, STATE_NAMES, STATE_UNITS

FORMAT_VERSION = "1"
VARIANTS = ("nominal", "adaptive")
TASKS = ("hover", "waypoint")

# metadata_props every shipped model carries (strings; JSON where marked)
REQUIRED_METADATA = (
    "gcnet_format",          # FORMAT_VERSION
    "input_names",           # JSON list, SPEC order
    "input_units",           # JSON list
    "output_names",          # JSON list ["u1".."u4"], normalized commands in [0, 1]
    "variant",               # nominal | adaptive
    "task",                  # hover | waypoint
    "scenario",              # dataset scenario name
    "rotor_limits",          # JSON {"name": ..., "w_min": rpm, "w_max": rpm}
    "dataset_manifest_sha256",
    "test_mse",
)
OUTPUT_NAMES = ("u1", "u2", "u3", "u4")
#: the vehicle of a model whose metadata names none (every shipped model predates the ``vehicle``
#: and ``vehicle_hash`` keys): the Bebop, its file's hash unknown, so accepted for a Bebop flight only
LEGACY_VEHICLE = "bebop"


class ModelError(ValueError):
    """A model file is unusable or not the model the caller asked for (the message says why)."""


def expected_inputs(variant: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(input names, units) of a variant, in SPEC order."""
    if variant == "nominal":
        return STATE_NAMES, STATE_UNITS
    if variant == "adaptive":
        return STATE_NAMES + M_EXT_NAMES, STATE_UNITS + M_EXT_UNITS
    raise ModelError(f"unknown variant {variant!r}; known: {list(VARIANTS)}")


def _json(meta: Mapping[str, str], key: str, path: str):
    try:
        return json.loads(meta[key])
    except json.JSONDecodeError as exc:
        raise ModelError(f"{path}: metadata {key!r} is not valid JSON: {exc}") from None


@dataclass(frozen=True)
class ModelInfo:
    """What a model's metadata and tensor shapes say it is, once checked."""

    n_inputs: int
    variant: str
    task: str
    limits: RotorLimits
    input_names: tuple[str, ...]
    vehicle: str = LEGACY_VEHICLE
    vehicle_hash: str = ""   # "": unknown (a model from before the key)


def model_vehicle(path: str, meta: Mapping[str, str]) -> tuple[str, str]:
    """(vehicle name, content hash or "" for unknown) a model's metadata says it was made for; a
    model without the ``vehicle`` key is the Bebop's (LEGACY_VEHICLE), hash unknown."""
    import re

    from quad_model.vehicle import NAME_PATTERN


    name = meta.get("vehicle", LEGACY_VEHICLE)
    if name == LEGACY_VEHICLE_TEXT:
        name = LEGACY_VEHICLE
    if not re.match(NAME_PATTERN, name):
        raise ModelError(f"{path}: metadata vehicle {name!r} is not a vehicle name")
    return name, meta.get("vehicle_hash", "")


def check_vehicle(path: str, vehicle: str, vehicle_hash: str, flight: VehicleParams) -> None:
    """Refuse (ModelError, one line) a model made for another vehicle than ``flight``'s: another
    name, or the same name with another content hash (both known: the vehicle file changed)."""
    same_file = not vehicle_hash or not flight.content_hash or vehicle_hash == flight.content_hash
    if vehicle == flight.name and same_file:
        return
    made = f"hash {vehicle_hash}" if vehicle_hash else "hash unknown"
    raise ModelError(f"model {Path(path).name} was made for vehicle {vehicle} ({made}), this flight flies "
                     f"{flight.name} (hash {flight.content_hash or 'unknown'})")


def check_metadata(path: str, meta: Mapping[str, str], input_shapes: list, output_shapes: list,
                   expect_variant: str | None = None, expect_task: str | None = None,
                   expect_limits: RotorLimits | None = None,
                   expect_n_inputs: int | None = None,
                   expect_vehicle: VehicleParams | None = None) -> ModelInfo:
    """The checks every backend (and the C export) makes of a model: its metadata keys and
    values, one (batch, n_inputs) input and one (batch, 4) output tensor, and what the caller
    expects (``expect_vehicle``: the vehicle flown; a model made for another is refused, see
    :func:`check_vehicle`). ``input_shapes`` / ``output_shapes``: one shape (a sequence of dims,
    int or a name) per tensor. ModelError names the first mismatch or missing key."""
    missing = [k for k in REQUIRED_METADATA if k not in meta]
    if missing:
        raise ModelError(f"{path}: missing metadata key(s) {missing}; a G&CNet model must carry "
                         f"{list(REQUIRED_METADATA)}")
    if meta["gcnet_format"] != FORMAT_VERSION:
        raise ModelError(f"{path}: metadata gcnet_format is {meta['gcnet_format']!r}, this "
                         f"policy reads {FORMAT_VERSION!r}")
    variant, task = meta["variant"], meta["task"]
    if variant not in VARIANTS:
        raise ModelError(f"{path}: metadata variant {variant!r} is not one of {list(VARIANTS)}")
    if task not in TASKS:
        raise ModelError(f"{path}: metadata task {task!r} is not one of {list(TASKS)}")
    vehicle, vehicle_hash = model_vehicle(path, meta)
    if expect_vehicle is not None:
        check_vehicle(path, vehicle, vehicle_hash, expect_vehicle)
    if expect_variant is not None and variant != expect_variant:
        raise ModelError(f"{path}: model variant is {variant!r}, expected {expect_variant!r}")
    if expect_task is not None and task != expect_task:
        raise ModelError(f"{path}: model task is {task!r}, expected {expect_task!r}")

    if len(input_shapes) != 1 or len(output_shapes) != 1:
        raise ModelError(f"{path}: needs exactly one input and one output tensor, has "
                         f"{len(input_shapes)} and {len(output_shapes)}")
    shape_in, shape_out = list(input_shapes[0]), list(output_shapes[0])
    if len(shape_in) != 2 or not isinstance(shape_in[1], int):
        raise ModelError(f"{path}: input tensor shape {shape_in} is not (batch, n_inputs)")
    if len(shape_out) != 2 or shape_out[1] != 4:
        raise ModelError(f"{path}: output tensor shape {shape_out} is not (batch, 4)")
    n_inputs = shape_in[1]
    names = tuple(_json(meta, "input_names", path))
    units = tuple(_json(meta, "input_units", path))
    want_names, want_units = expected_inputs(variant)
    want_n = NX_ADAPTIVE if variant == "adaptive" else NX
    if n_inputs != want_n:
        raise ModelError(f"{path}: a {variant} model must take {want_n} inputs, the graph "
                         f"takes {n_inputs}")
    if expect_n_inputs is not None and n_inputs != expect_n_inputs:
        raise ModelError(f"{path}: model takes {n_inputs} inputs, expected {expect_n_inputs}")
    if names != want_names:
        raise ModelError(f"{path}: metadata input_names {list(names)} differ from the "
                         f"{variant} inputs {list(want_names)}")
    if units != want_units:
        raise ModelError(f"{path}: metadata input_units {list(units)} differ from "
                         f"{list(want_units)}")
    if tuple(_json(meta, "output_names", path)) != OUTPUT_NAMES:
        raise ModelError(f"{path}: metadata output_names must be {list(OUTPUT_NAMES)}")
    lim = _json(meta, "rotor_limits", path)
    try:
        limits = RotorLimits(float(lim["w_min"]), float(lim["w_max"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelError(f"{path}: metadata rotor_limits {meta['rotor_limits']!r} is not "
                         f'{{"w_min": rpm, "w_max": rpm}}: {exc}') from None
    if expect_limits is not None and (
            not math.isclose(limits.w_min, expect_limits.w_min)
            or not math.isclose(limits.w_max, expect_limits.w_max)):
        raise ModelError(f"{path}: model rotor limits {limits.w_min:g}..{limits.w_max:g} rpm, "
                         f"expected {expect_limits.w_min:g}..{expect_limits.w_max:g} rpm")
    return ModelInfo(n_inputs, variant, task, limits, names, vehicle, vehicle_hash)


#: what an earlier C export wrote as the vehicle (prose, not a name): read as the Bebop
LEGACY_VEHICLE_TEXT = "Parrot Bebop 1: the identified model of quad_model (config/bebop.yaml, docs/model.md)"
