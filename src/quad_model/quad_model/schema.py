"""Typed configuration sections: the strict base every YAML section of the stack validates with,
and the one-line errors it gives.

Every section is a pydantic model derived from :class:`Section`: unknown keys are refused with the
closest valid name, nothing is coerced (``"false"`` is not a bool, ``"1"`` not a number, ``true``
not a number), every number is finite, and ranges are stated on the fields (``Field(ge=..)``).
A field's ``description`` is what the users' manual says of it (docs/scenarios.md is made from
these models). :func:`validate` turns pydantic's report into one line naming the file, the key
path and the value: ``bad.yaml: start.positon: unknown key; did you mean 'position'?``.
"""
from __future__ import annotations

import difflib
from typing import Annotated, Any, Literal, TypeVar, get_args, get_origin

from pydantic import BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, field_validator

#: s of sim time: the longest flight a scenario may ask for (an hour; a typo like 1e9 is refused)
MAX_DURATION = 3600.0
#: a 3-vector of finite numbers (a YAML list of three)
Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]


class SchemaError(ValueError):
    """A configuration value is malformed; the message is one line naming the file and the key."""


class Section(BaseModel):
    """Strict base of every configuration section (see the module docstring)."""

    model_config = ConfigDict(strict=True, extra="forbid", allow_inf_nan=False, validate_default=True,
                              frozen=True)


M = TypeVar("M", bound=BaseModel)
#: the tags of tagged unions (values of a ``type`` field), which pydantic puts in error locations
_TAGS: set[str] = set()


def not_below(field: str, lower: str):
    """A validator for a Section: ``field`` must be >= the (already validated) field ``lower``
    (an interval's max and its min, a range of steps' max and its start)."""
    def check(cls, v: float, info: ValidationInfo) -> float:
        lo = info.data.get(lower)
        if lo is not None and v < lo:
            raise ValueError(f"must be >= {lower} ({lo:g})")
        return v
    return field_validator(field, mode="after")(classmethod(check))


def tag(*values: str) -> Any:
    """The annotation of a tagged union's ``type`` field: ``type: tag("gcnet")``."""
    _TAGS.update(values)
    return Literal[values]


def validate(model: type[M], data: Any, source: str, prefix: str = "",
             error: type[SchemaError] = SchemaError) -> M:
    """``data`` (a YAML mapping; None is an empty one) -> the validated ``model``.

    Raises ``error`` (a SchemaError) "source: prefix.key.path: problem, got value" for the first
    problem found (the count of the others follows it)."""
    try:
        return model.model_validate({} if data is None else data)
    except ValidationError as exc:
        raise error(describe(exc, model, source, prefix)) from None


def describe(exc: ValidationError, model: type[BaseModel], source: str, prefix: str = "") -> str:
    """pydantic's report -> one line about its first error (see :func:`validate`)."""
    # an unknown key first: a misspelt key also makes its proper name "missing"
    errors = sorted(exc.errors(include_url=False), key=lambda e: e["type"] != "extra_forbidden")
    err = errors[0]
    loc = [str(p) for p in err["loc"] if not _is_union_branch(p)]
    path = ".".join(filter(None, [prefix, *_join_indices(loc)])) or "(top level)"
    more = f" (and {len(errors) - 1} more problem{'s' * (len(errors) > 2)})" if len(errors) > 1 else ""
    kind = err["type"]
    if kind == "extra_forbidden":
        missing = [str(e["loc"][-1]) for e in errors if e["type"] == "missing" and e["loc"][:-1] == err["loc"][:-1]]
        return f"{source}: {path}: unknown key; {closest(loc[-1], field_names(model, err['loc'][:-1]), missing)}{more}"
    if kind == "missing":
        return f"{source}: {path}: required key missing{more}"
    msg = err["msg"]
    msg = msg[0].lower() + msg[1:]
    if kind.startswith("value_error"):   # our own validators' messages
        msg = msg.removeprefix("value error, ")
    got = err.get("input")
    # a whole mapping is no help in one line: the message names what is wrong in it
    return f"{source}: {path}: {msg}{'' if isinstance(got, dict) else f', got {got!r}'}{more}"


def closest(name: str, valid: list[str], prefer: list[str] = ()) -> str:
    """"did you mean 'x'?" for the valid name nearest to ``name`` (a required one that is missing
    first: ``modle`` for a missing ``model``), else the list of valid names."""
    for pool in (list(prefer), valid):
        near = difflib.get_close_matches(name, pool, n=1, cutoff=0.6)
        near = near or [v for v in pool if len(name) >= 3 and (v.startswith(name) or name.startswith(v))][:1]
        if near:
            return f"did you mean {near[0]!r}?"
    return f"valid: {', '.join(valid)}" if valid else "no keys are valid here"


def _is_union_branch(part: Any) -> bool:
    # pydantic names the branch of a union in the location: 'list[...]', 'literal[...]',
    # 'function-after[...]', or a tagged union's tag (a value of the branch's ``type``)
    return isinstance(part, str) and ("[" in part or part.startswith("function-") or part in _TAGS)


def _join_indices(loc: list[str]) -> list[str]:
    """['faults', '0', 'at'] -> ['faults[0]', 'at']."""
    out: list[str] = []
    for part in loc:
        if part.isdigit() and out:
            out[-1] += f"[{part}]"
        else:
            out.append(part)
    return out


def field_names(model: type[BaseModel], loc: tuple = ()) -> list[str]:
    """The valid keys of the (sub)section of ``model`` at location ``loc`` (pydantic's, which names
    a tagged union's branch by its tag)."""
    candidates: list[Any] = [model]
    for part in loc:
        if isinstance(part, int):
            continue
        tagged = [m for m in candidates if "type" in m.model_fields and part in get_args(m.model_fields["type"].annotation)]
        if tagged:
            candidates = tagged
            continue
        field = next((m.model_fields[part] for m in candidates if part in m.model_fields), None)
        if field is None:   # a mapping's key, a list's index, a union's branch: the same section
            continue
        candidates = list(_models_in(field.annotation))
        if not candidates:
            return []
    return sorted(candidates[0].model_fields) if len(candidates) == 1 else []


def _models_in(tp: Any):
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        yield tp
        return
    if get_origin(tp) is not None or get_args(tp):
        for arg in get_args(tp):
            yield from _models_in(arg)
