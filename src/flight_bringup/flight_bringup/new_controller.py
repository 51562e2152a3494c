"""``flight-new-controller NAME [--dir DIR] [--type TYPE]``: a new controller package from the
template (templates/controller/example_controller of this package): a pure control law, its node,
its scenario section, a scenario and a test, named NAME, the scenario type TYPE (default: NAME
without a ``_controller`` suffix). Install it and fly it; no file of the stack changes
(docs/adding_a_controller.md).
"""
from __future__ import annotations

import argparse
import keyword
import re
import shutil
import sys
from pathlib import Path

#: the template package
TEMPLATE = Path(__file__).resolve().parent.parent / "templates" / "controller" / "example_controller"
_NAME = re.compile(r"^[a-z][a-z0-9_]*$")


def camel(name: str) -> str:
    return "".join(part.capitalize() for part in name.split("_"))


def render(text: str, name: str, type_: str) -> str:
    """The template's text with its names replaced (package, classes, scenario type)."""
    stem = camel(type_)
    text = (text.replace("example_controller", name).replace("ExampleNode", f"{stem}Node")
            .replace("ExampleControl", f"{stem}Control").replace("example_hover", f"{type_}_hover"))
    return re.sub(r"\bexample\b", type_, text)


def create(name: str, parent: Path, type_: str | None = None) -> Path:
    """Make package ``name`` under ``parent`` from the template -> its directory. ValueError (one
    line) for a name that cannot be a package or a directory that exists."""
    type_ = type_ or name.removesuffix("_controller")
    for what, v in (("package name", name), ("type", type_)):
        if not _NAME.match(v) or keyword.iskeyword(v):
            raise ValueError(f"{what} {v!r} must be lower case letters, digits and _ (a Python name), "
                             "starting with a letter")
    root = parent / name
    if root.exists():
        raise ValueError(f"{root} exists; choose another name or --dir")
    for src in sorted(TEMPLATE.rglob("*")):
        if "__pycache__" in src.parts or src.suffix == ".pyc":
            continue
        rel = Path(render(str(src.relative_to(TEMPLATE)), name, type_))
        dst = root / rel
        if src.is_dir():
            dst.mkdir(parents=True, exist_ok=True)
            continue
        dst.parent.mkdir(parents=True, exist_ok=True)
        dst.write_text(render(src.read_text(), name, type_))
        shutil.copymode(src, dst)
    return root


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="flight-new-controller", description="a new controller package from the template "
                                 "(docs/adding_a_controller.md)")
    ap.add_argument("name", help="the package (and node) name, e.g. my_controller")
    ap.add_argument("--dir", default=".", help="where to make it (default: here)")
    ap.add_argument("--type", default=None, help="the scenario's controller type (default: NAME without _controller)")
    args = ap.parse_args(argv)
    try:
        root = create(args.name, Path(args.dir), args.type)
    except (ValueError, OSError) as exc:
        print(f"flight-new-controller: {exc}", file=sys.stderr)
        return 2
    type_ = args.type or args.name.removesuffix("_controller")
    bin_dir = Path(sys.executable).parent
    print(f"made {root}: the law in {args.name}/law.py, the node in {args.name}/node.py, the scenario keys in "
          f"{args.name}/scenario_section.py\nnext:\n  {bin_dir / 'pip'} install --no-build-isolation -e {root}\n"
          f"  {bin_dir / 'flight-run'} {root / 'scenarios' / f'{type_}_hover.yaml'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
