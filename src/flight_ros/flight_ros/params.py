"""Parameters of a node: declared from its one table of defaults, unknown ones refused, listed by --help.

A node class states ``PARAMETERS``: name -> ``Param(default, help)``; ``declare_table`` declares
every entry (so ``-p name:=value`` and ``--params-file`` set them), and refuses, in one line with
the valid names, any parameter given to the node that it does not declare (ROS would silently
ignore it). ``help_text`` renders the table for ``--help``.

A node reads its parameters once, at start: each is declared read-only (``ParameterDescriptor
(read_only=True)``, which ``ros2 param describe`` shows), so that a ``set_parameters`` call on the
running node is refused instead of reporting a change that nothing applies; ``read_only_reason``
gives the refusal's words (``FlightNode.set_parameters_atomically``). A parameter that its node
does apply in flight says so with ``Param(..., live=True)`` and stays writable.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

# parameters every rclpy node takes
_IMPLICIT = {"use_sim_time", "start_type_description_service"}


@dataclass(frozen=True)
class Param:
    """A parameter's default (its type too) and what it means, with its unit."""

    default: Any
    help: str = ""
    #: True: the node applies a new value in flight (a set_parameters call on the running node);
    #: False: read once at start, then read-only (every parameter of the graph today)
    live: bool = False


def declare_table(node, table: dict[str, Param], composed: bool = False) -> dict[str, Any]:
    """Declare every entry of ``table`` on ``node`` (read-only unless ``live``); -> the values in
    effect (after -p / --params-file).

    An integer given for a float parameter (``-p delay:=1``) is taken as that float. Raises
    ValueError naming the node, the unknown parameters and the valid ones; ``composed`` (the node
    is built in a flight_container) adds how to give a parameter to one node of the container.
    """
    from rcl_interfaces.msg import ParameterDescriptor

    unknown = sorted(set(getattr(node, "_parameter_overrides", {})) - set(table) - _IMPLICIT)
    if unknown:
        hint = ("; in a flight_container a parameter without a node name (-p NAME:=VALUE, a params file's "
                f"/** section) goes to every node: give it to one as -p NODE:{unknown[0]}:=VALUE" if composed else "")
        raise ValueError(f"{node.get_name()}: unknown parameter(s) {', '.join(unknown)}; "
                         f"valid: {', '.join(sorted(table))} (see --help){hint}")
    values = {}
    for name, p in table.items():
        # dynamic typing lets "1" stand for 1.0; the pure configs' validation catches real type errors
        node.declare_parameter(name, p.default, ParameterDescriptor(description=p.help, dynamic_typing=True,
                                                                   read_only=not p.live))
        v = node.get_parameter(name).value
        if isinstance(p.default, float) and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        values[name] = v
    return values


def read_only_reason(node_name: str, names: list[str]) -> str:
    """The words with which a node refuses to set parameters it reads only at start."""
    if len(names) == 1:
        return f"{node_name}: parameter {names[0]} cannot change in flight (read at start)"
    return f"{node_name}: parameters {', '.join(names)} cannot change in flight (read at start)"


def table_from_params_file(path: str | Path, section: str) -> dict[str, Param]:
    """The ``<section>: ros__parameters:`` mapping of a ROS params file as a table; each entry's
    help is its line's comment (``key: value  # meaning, unit``)."""
    import yaml

    text = Path(path).read_text()
    values = (yaml.safe_load(text) or {})[section]["ros__parameters"]
    comments = {m.group(1): m.group(2).strip() for m in re.finditer(r"^\s+(\w+):[^#\n]*#(.*)$", text, re.M)}
    return {k: Param(v, comments.get(k, "")) for k, v in values.items()}


def parse_counts(text: str) -> dict[str, int]:
    """"/state/odom=2,/imu=1" -> {"/state/odom": 2, "/imu": 1} (``format_counts``'s inverse)."""
    out = {}
    for item in filter(None, (i.strip() for i in text.split(","))):
        topic, sep, n = item.rpartition("=")
        if not sep or not n.isdigit():
            raise ValueError(f"expect_subscribers: {item!r} is not topic=count")
        out[topic] = int(n)
    return out


def parse_senders(text: str) -> dict[str, tuple[str, ...]]:
    """"imu=plant,/tf=plant+ekf" -> {"imu": ("plant",), "/tf": ("plant", "ekf")} (the ``senders``
    parameter: each topic's publishing nodes, '+' between them where a topic has several)."""
    out = {}
    for item in filter(None, (i.strip() for i in text.split(","))):
        topic, sep, nodes = item.rpartition("=")
        names = tuple(n for n in nodes.split("+") if n)
        if not sep or not topic or not names:
            raise ValueError(f"senders: {item!r} is not topic=node (or topic=node+node)")
        out[topic] = names
    return out


def format_counts(counts: dict[str, int]) -> str:
    """{"/state/odom": 2} -> "/state/odom=2" (a parameter value, ``parse_counts``'s inverse)."""
    return ",".join(f"{t}={n}" for t, n in sorted(counts.items()))


def help_text(prog: str, summary: str, table: dict[str, Param], publishes: tuple[str, ...] = (),
              subscribes: tuple[str, ...] = ()) -> str:
    """--help of a node executable: what it does, its topics and its parameters with defaults."""
    from quad_model import topics

    lines = [f"usage: {prog} [--ros-args -p NAME:=VALUE ... --params-file FILE -r FROM:=TO]", "", summary.strip(), ""]
    for title, names in (("publishes", publishes), ("subscribes", subscribes)):
        if names:
            lines.append(f"{title}:")
            lines += [f"  {t:22s} {topics.TYPES.get(t, '')}" for t in names]
            lines.append("")
    lines.append("parameters (name, default, meaning; read at start, read-only in flight unless marked live):")
    width = max((len(n) for n in table), default=0)
    for name, p in table.items():
        lines.append(f"  {name:{width}s}  {p.default!r:>22}  {'[live] ' if p.live else ''}{p.help}")
    return "\n".join(lines)


def _vehicle_param() -> Param:
    from quad_model.params import DEFAULT_VEHICLE

    return Param(DEFAULT_VEHICLE, "the vehicle whose model parameters this node uses: a shipped vehicle file of "
                                  "quad_model (config/vehicles/<name>.yaml; set by the launcher from the scenario's "
                                  "vehicle key)")


#: the one declaration of ``vehicle``, the parameter of every node that loads the model
#: parameters (plant, ekf, moment_estimator, the controllers): add ``VEHICLE_PARAMETERS`` to a table
VEHICLE_PARAMETERS = {"vehicle": _vehicle_param()}


def load_vehicle(params: dict[str, Any], params_file: str = ""):
    """The model parameters a node's ``vehicle`` parameter names, or those of
    ``params_file`` (a path wins over the default name; a path and another name: refused in one
    line) -> quad_model.VehicleParams; quad_model.ParameterError names what is wrong."""
    from quad_model import load_params
    from quad_model.params import DEFAULT_VEHICLE, ParameterError

    name = params["vehicle"]
    if not params_file:
        return load_params(vehicle=name)
    if name != DEFAULT_VEHICLE:
        raise ParameterError(f"parameters params_file and vehicle: give a parameter file or a vehicle name, "
                             f"not both ({params_file}, {name!r})")
    return load_params(params_file)
