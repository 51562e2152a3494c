"""``python -m flight_bringup.scenario_docs [OUT.md]``: the reference of every scenario key, made
from the typed schema (flight_bringup.scenario.ScenarioModel and the plant's sections), so that the
page cannot drift from what is validated (a test compares them)."""
from __future__ import annotations

import typing

import annotated_types as at
from pydantic import BaseModel

from quad_model.schema import MAX_DURATION

from quad_model.controller_plugin import controller_sections

from .scenario import ScenarioModel


def _lengths(meta) -> tuple[int | None, int | None]:
    """(min, max) length stated in Annotated metadata (MinLen/MaxLen or a Field holding them)."""
    lo = hi = None
    for m in meta:
        for inner in [m, *getattr(m, "metadata", [])]:
            lo = getattr(inner, "min_length", lo)
            hi = getattr(inner, "max_length", hi)
    return lo, hi


def _type_name(tp) -> str:
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is typing.Annotated:
        lo, hi = _lengths(args[1:])
        if args[0] == list[float] and lo is not None and lo == hi:
            return "[" + ", ".join(["number"] * lo) + "]"
        return _type_name(args[0])
    if origin is typing.Literal:
        return " / ".join(f"`{a}`" for a in args)
    if origin in (typing.Union, getattr(__import__("types"), "UnionType", None)):
        names = [_type_name(a) for a in args if a is not type(None)]
        return " or ".join(names) + (" (optional)" if type(None) in args else "")
    if origin is list:
        inner = args[0] if args else None
        return "list of numbers" if inner is float else f"list of {_type_name(inner)}"
    if origin is dict:
        return f"mapping of {_type_name(args[1]) if args else 'values'}"
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return "section"
    return {float: "number", int: "integer", bool: "true / false", str: "text"}.get(tp, getattr(tp, "__name__", str(tp)))


def _range(field) -> str:
    parts = []
    meta = list(field.metadata)
    ann = field.annotation
    if typing.get_origin(ann) is typing.Annotated:
        meta += list(typing.get_args(ann)[1:])
    for m in meta:
        for cls, attr, sym in ((at.Gt, "gt", ">"), (at.Ge, "ge", ">="), (at.Lt, "lt", "<"), (at.Le, "le", "<=")):
            if isinstance(m, cls):
                bound = getattr(m, attr)
                parts.append(f"{sym} {int(bound) if float(bound).is_integer() else round(bound, 4)}")
    lo, hi = _lengths(meta)
    if lo != hi or typing.get_origin(_strip(ann)) is not list or typing.get_args(_strip(ann))[0] is not float:
        if lo is not None and lo > 1:
            parts.append(f"at least {lo} entries")
        if hi is not None:
            parts.append(f"at most {hi} entries")
    return ", ".join(parts)


def _strip(tp):
    return typing.get_args(tp)[0] if typing.get_origin(tp) is typing.Annotated else tp


def _default(field) -> str:
    if field.is_required():
        return "required"
    d = field.default
    if isinstance(d, BaseModel):
        return ""
    return f"`{d!r}`" if d not in (None, "", [], {}) else ("absent" if d is None else f"`{d!r}`")


def _rows(model: type[BaseModel], prefix: str = "") -> list[str]:
    rows = []
    for name, field in model.model_fields.items():
        key = f"{prefix}{name}"
        sub = field.annotation if isinstance(field.annotation, type) and issubclass(field.annotation, BaseModel) else None
        if name == "controller" and not prefix:
            sections = controller_sections()
            rows.append(f"| `controller` | section | required | | {field.description}: one of the "
                        f"{len(sections)} below |")
            for cls in sections.values():
                rows += _rows(cls, f"controller ({cls.model_fields['type'].description}).")
            continue
        tp = typing.Annotated[field.annotation, *field.metadata] if field.metadata else field.annotation
        rows.append(f"| `{key}` | {_type_name(tp)} | {_default(field)} | {_range(field)} | "
                    f"{(field.description or '').replace('|', '/')} |")
        if sub is not None:
            rows += _rows(sub, f"{key}.")
    return rows


def render() -> str:
    lines = ["# Scenario keys", "",
             "Made by `python -m flight_bringup.scenario_docs docs/scenario_keys.md` from the typed schema that",
             "validates every scenario (`flight_bringup.scenario.ScenarioModel`), so it cannot drift from the code.",
             "Every key is checked before any process starts: an unknown key is refused with the closest valid",
             "name, nothing is coerced (`\"false\"` is not a boolean, `\"1\"` not a number), every number must be",
             f"finite and within its range, a flight lasts at most {MAX_DURATION:g} s of sim time, and parameters",
             "given to nodes (`estimator.*`, `controller.params`) are checked against the nodes' own tables",
             "(docs/nodes.md). An error is one line naming the file, the key path and the value. `base` and",
             "`noise_scale` are applied before the check (docs/scenarios.md).", "",
             "| key | type | default | range | meaning |", "|---|---|---|---|---|"]
    lines += _rows(ScenarioModel)
    lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from flight_ros.node_docs import write_page

    return write_page(render, argv)


if __name__ == "__main__":
    raise SystemExit(main())
