"""Each package.xml declares what its code imports, no more, no less (as ros2/examples keeps them):
the <exec_depend>/<depend> keys of src/<pkg>/package.xml against the top-level modules that the .py
files under src/<pkg>/<pkg>/ import (module level and inside functions; relative imports, the
package itself and the standard library left out)."""
import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = sorted(p.parent.name for p in (ROOT / "src").glob("*/package.xml"))

# ROS packages imported under their own name, which is also their rosdep key
ROS_PACKAGES = {
    "ament_index_python", "builtin_interfaces", "diagnostic_msgs", "geometry_msgs", "nav_msgs",
    "rcl_interfaces", "rclpy", "rosgraph_msgs", "sensor_msgs", "std_msgs", "tf2_msgs",
    "visualization_msgs",
}

# third-party Python modules -> rosdep keys. Keys with a standard rosdep entry keep it (python3-numpy,
# python3-scipy, python3-yaml, python3-pydantic, python3-matplotlib, python3-tqdm, python3-psutil,
# python3-websockets, ...); those without one follow the same convention, python3-<pip name>
# (foxglove -> pip foxglove-sdk -> python3-foxglove-sdk). One mapping for every package: a module not
# here fails the test until it is added.
ROSDEP_KEYS = {
    "annotated_types": "python3-annotated-types",
    "casadi": "python3-casadi",
    "distributed": "python3-distributed",
    "foxglove": "python3-foxglove-sdk",
    "lz4": "python3-lz4",
    "matplotlib": "python3-matplotlib",
    "mcap": "python3-mcap",
    "mcap_ros2": "python3-mcap-ros2-support",
    "numpy": "python3-numpy",
    "onnx": "python3-onnx",
    "onnxruntime": "python3-onnxruntime",
    "psutil": "python3-psutil",
    "pydantic": "python3-pydantic",
    "rosbags": "python3-rosbags",
    "scipy": "python3-scipy",
    "torch": "python3-torch",
    "tqdm": "python3-tqdm",
    "websockets": "python3-websockets",
    "yaml": "python3-yaml",
    "zstandard": "python3-zstandard",
}


def imported_modules(pkg: str) -> dict[str, set[str]]:
    """Top-level module -> the files (relative to src/<pkg>/) of package `pkg` that import it."""
    found: dict[str, set[str]] = {}
    base = ROOT / "src" / pkg
    for path in sorted((base / pkg).rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                if top != pkg and top not in sys.stdlib_module_names:
                    found.setdefault(top, set()).add(str(path.relative_to(base)))
    return found


def rosdep_key(module: str) -> str | None:
    if module in PACKAGES or module in ROS_PACKAGES:
        return module
    return ROSDEP_KEYS.get(module)


def declared(pkg: str) -> set[str]:
    root = ET.parse(ROOT / "src" / pkg / "package.xml").getroot()
    return {e.text.strip() for tag in ("exec_depend", "depend") for e in root.iter(tag)}


def test_every_package_is_checked():
    assert len(PACKAGES) >= 9, PACKAGES


@pytest.mark.parametrize("pkg", PACKAGES)
def test_package_xml_matches_imports(pkg):
    modules = imported_modules(pkg)
    unmapped = sorted(m for m in modules if rosdep_key(m) is None)
    assert not unmapped, (f"{pkg} imports modules with no rosdep key in ROSDEP_KEYS or ROS_PACKAGES: "
                          + ", ".join(f"{m} ({', '.join(sorted(modules[m]))})" for m in unmapped))
    needed = {rosdep_key(m): m for m in modules}
    have = declared(pkg)
    missing = sorted(set(needed) - have)
    stale = sorted(have - set(needed))
    lines = [f"src/{pkg}/package.xml does not match the imports of src/{pkg}/{pkg}/:"]
    lines += [f"  missing <exec_depend>{k}</exec_depend> (imported by {', '.join(sorted(modules[needed[k]]))})"
              for k in missing]
    lines += [f"  stale <exec_depend>{k}</exec_depend> (nothing imports it)" for k in stale]
    assert not missing and not stale, "\n".join(lines)
