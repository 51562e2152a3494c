"""ROS boundary of the estimator nodes: QoS, stamps, parameter declaration, message checks, spinning.

Only the node modules import this (it imports rclpy); the estimator cores never do.
"""
from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import JointState

from quad_model import topics
from quad_model.units import rad_s_to_rpm

from quad_sim.ros_io import STREAM_QOS, announce_ready_when_matched, uninitialised_odometry  # noqa: F401  (shared)


def stamp_seconds(stamp: Time) -> float:
    """builtin_interfaces/Time -> seconds (sim time)."""
    return stamp.sec + 1e-9 * stamp.nanosec


def stamp_key(stamp: Time) -> int:
    """builtin_interfaces/Time -> integer nanoseconds: an exact key for matching messages of one tick."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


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


def rotor_rpm(msg: JointState) -> np.ndarray:
    """JointState rotor_1..4 [rad/s] (any name order) -> (4,) rpm in rotor order; ValueError if malformed."""
    names = list(msg.name)
    if len(msg.velocity) != 4 or len(names) != 4:
        raise ValueError(f"rotor_speeds must carry 4 named velocities, got names {names} and "
                         f"{len(msg.velocity)} velocities")
    try:
        idx = [names.index(j) for j in topics.ROTOR_JOINTS]
    except ValueError:
        raise ValueError(f"rotor_speeds names must be {list(topics.ROTOR_JOINTS)}, got {names}") from None
    return rad_s_to_rpm(np.asarray(msg.velocity, dtype=float)[idx])


def all_finite(*values: float) -> bool:
    """True when every scalar is finite."""
    return all(math.isfinite(v) for v in values)


class WarnLimiter:
    """Log the first few warnings of each kind, then every 100th, with the running count.

    Not the logger's throttle: that one runs on the node clock, which is sim time here.
    """

    def __init__(self, node: Node, first: int = 5, every: int = 100):
        self._log = node.get_logger()
        self._counts: dict[str, int] = {}
        self._first, self._every = first, every

    def __call__(self, kind: str, text: str) -> None:
        n = self._counts.get(kind, 0) + 1
        self._counts[kind] = n
        if n <= self._first or n % self._every == 0:
            self._log.warning(f"{text} [{kind} #{n}]")

    @property
    def counts(self) -> dict[str, int]:
        return dict(self._counts)


def run_node(make_node: Callable[[], Node], args: list[str] | None = None) -> int:
    """rclpy.init, build the node, spin it on the EventsExecutor until Ctrl-C / SIGTERM, shut down."""
    from rclpy.experimental import EventsExecutor

    rclpy.init(args=args)  # installs the SIGINT and SIGTERM handlers that end the spin
    node = None
    try:
        node = make_node()
        executor = EventsExecutor()
        executor.add_node(node)
        # not executor.spin(): EventsExecutor.spin() blocks in C++ and is not woken by the shutdown
        # that rclpy's SIGINT/SIGTERM handler performs (measured: the process never exits); a short
        # spin_once timeout returns to Python, which then sees the shutdown or KeyboardInterrupt
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
