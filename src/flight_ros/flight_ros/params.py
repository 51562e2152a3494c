"""Parameters of a node, declared from its one defaults mapping (e.g. a ROS params file section)."""
from __future__ import annotations

from typing import Any

from rclpy.node import Node


def declare_from_defaults(node: Node, defaults: dict[str, Any]) -> dict[str, Any]:
    """Declare every entry of ``defaults`` as a parameter; -> the values in effect (after -p / --params-file).

    An integer given for a float parameter (``-p delay:=1``) is accepted as that float.
    """
    from rcl_interfaces.msg import ParameterDescriptor

    values = {}
    for name, default in defaults.items():
        # dynamic typing lets "1" stand for 1.0; the pure config's validation catches real type errors
        node.declare_parameter(name, default, ParameterDescriptor(dynamic_typing=True))
        values[name] = node.get_parameter(name).value
    for name, default in defaults.items():
        v = values[name]
        if isinstance(default, float) and isinstance(v, int) and not isinstance(v, bool):
            values[name] = float(v)
    return values
