"""``python -m flight_ros.node_docs [OUT.md]``: the users' page of every node's topics and parameters,
made from the nodes' own tables (so the page cannot drift from the code; a test compares them)."""
from __future__ import annotations

import sys
from pathlib import Path

from quad_model import topics

from .container import registered_nodes

# executable name of each node (``ros2 run <package> <executable>``)
EXECUTABLES = {"ekf": "ekf_node"}


def render() -> str:
    lines = ["# Nodes", "",
             "Made by `python -m flight_ros.node_docs docs/nodes.md` from the nodes' parameter tables; every node",
             "also prints this with `--help`. Set parameters with `--ros-args -p name:=value` or `--params-file`;",
             "a parameter a node does not declare is refused with the list of valid ones.", ""]
    for name, ep in sorted(registered_nodes().items()):
        cls = ep.load()
        pkg = ep.value.split(".")[0]
        doc = (sys.modules[cls.__module__].__doc__ or "").strip().split("\n\n")[0]
        lines += [f"## {name}", "", f"`ros2 run {pkg} {EXECUTABLES.get(name, name)}`, or `{name}` in a "
                  f"`flight_container --nodes ...`", "", " ".join(doc.split()), ""]
        for title, names in (("Publishes", cls.PUBLISHES), ("Subscribes", cls.SUBSCRIBES)):
            if names:
                lines.append(f"{title}: " + ", ".join(f"`{t}` ({topics.TYPES[t]})" if t in topics.TYPES else t
                                                      for t in names) + ".")
        lines += ["", "| parameter | default | meaning |", "|---|---|---|"]
        for pname, p in {**cls.parameter_table(), **cls.BASE_PARAMETERS}.items():
            lines.append(f"| `{pname}` | `{p.default!r}` | {p.help.replace('|', '/')} |")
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
