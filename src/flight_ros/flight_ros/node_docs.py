"""``python -m flight_ros.node_docs [OUT.md]``: the users' page of every node's topics and parameters,
made from the nodes' own tables (so the page cannot drift from the code; a test compares them)."""
from __future__ import annotations

import sys
from pathlib import Path

from quad_model import topics

from .container import registered_nodes


HEADER = """# Nodes

Made by `python -m flight_ros.node_docs docs/nodes.md` from the nodes' parameter tables; every node
also prints this with `--help`. Set parameters with `--ros-args -p name:=value` or `--params-file`;
a parameter a node does not declare is refused with the list of valid ones.

## Parameters are read at start

A node reads its parameters once, when it starts, and declares each one read-only (`ros2 param
describe` lists it with `Read only: true`). A `set_parameters` call on the running node (a call of
its `/<node>/set_parameters` service from any node, as `ros2 param set /plant duration 5.0` makes)
is refused and changes nothing, with a reason that says so: `plant: parameter duration cannot
change in flight (read at start)` (ros2cli prints `Setting parameter failed: ` before it). Through
`/<node>/set_parameters_atomically` none of the request is set: `plant: parameters duration, seed
cannot change in flight (read at start)`. To fly other values, start the node, or the flight, with
them. A parameter that its node applies in flight is marked **live** in its table below and stays
writable (`Param(..., live=True)` in the node's table); none is today.

Two parameters are rclpy's own, on every node, and left as rclpy handles them:
`start_type_description_service` is read-only (rclpy: `Trying to set a read-only parameter:
start_type_description_service.`), and `use_sim_time` can be set at start or in flight (rclpy
accepts it and switches the node's ROS clock to `/clock`). Here it changes nothing a node does:
no node reads its ROS clock (each takes time from the stamps of its inputs, the recorder from
`/clock` messages; timers run on the steady clock), so it costs only the `/clock` subscription
rclpy then makes; the scenarios do not set it.

## Parameters in a flight_container

The nodes of one `flight_container` process share its `--ros-args`:

- `-p name:=value` goes to every node of the container. A node that does not declare `name`
  refuses it before the flight, and the container exits 2:
  `flight_container --nodes ekf,moment_estimator --ros-args -p cutoff_hz:=5.0` prints
  `flight_container: ekf: unknown parameter(s) cutoff_hz; valid: accel_bias_random_walk, ...
  (see --help); in a flight_container a parameter without a node name (-p NAME:=VALUE, a params
  file's /** section) goes to every node: give it to one as -p NODE:cutoff_hz:=VALUE`.
  A parameter that every node declares (`start_after`, say) is set on each.
- `-p node:name:=value` (rcl's node-name prefix) goes to that node only:
  `-p moment_estimator:cutoff_hz:=5.0` (the other nodes do not see it). The prefix is the node's
  name as it runs (after `-r ekf:__node:=ekf2`, `ekf2`) and cannot hold a namespace (`-p /ekf:...`:
  `flight_container: bad --ros-args: failed to initialize rcl: Couldn't parse parameter override
  rule: ...`, exit 2), so a node in a namespace (`-r __ns:=/a`) takes no prefixed `-p`: give it a
  params file section (`/a/ekf:`). A prefix that names no node of the process is ignored without
  a word (rcl's rule): `-p ekff:max_imu_gap:=0.2` starts the container with every default.
- `--params-file`: each node takes its own section (`moment_estimator: ros__parameters: ...`) and
  the `/**:` section, which, as a plain `-p`, goes to every node (and is refused as above by those
  that do not declare a name of it); a section for a node that is not in the process is ignored
  (the launcher writes one file for all its processes).
"""


def render() -> str:
    lines = [HEADER]
    for name, ep in sorted(registered_nodes().items()):
        cls = ep.load()
        pkg = ep.value.split(".")[0]
        doc = (sys.modules[cls.__module__].__doc__ or "").strip().split("\n\n")[0]
        lines += [f"## {name}", "", f"`ros2 run {pkg} {cls.EXECUTABLE or name}`, or `{name}` in a "
                  f"`flight_container --nodes ...`", "", " ".join(doc.split()), ""]
        for title, names in (("Publishes", cls.PUBLISHES), ("Subscribes", cls.SUBSCRIBES)):
            if names:
                lines.append(f"{title}: " + ", ".join(f"`{t}` ({topics.TYPES[t]})" if t in topics.TYPES else t
                                                      for t in names) + ".")
        lines += ["", "| parameter | default | meaning |", "|---|---|---|"]
        for pname, p in {**cls.parameter_table(), **cls.BASE_PARAMETERS}.items():
            live = "**live**: " if p.live else ""
            lines.append(f"| `{pname}` | `{p.default!r}` | {live}{p.help.replace('|', '/')} |")
        lines.append("")
    return "\n".join(lines)


def write_page(render_page, argv: list[str] | None = None) -> int:
    """A generated page's command: ``render_page()`` to the file argv[0], or to stdout."""
    argv = sys.argv[1:] if argv is None else argv
    text = render_page()
    if argv:
        Path(argv[0]).write_text(text)
    else:
        print(text)
    return 0


def main(argv: list[str] | None = None) -> int:
    return write_page(render, argv)


if __name__ == "__main__":
    raise SystemExit(main())
