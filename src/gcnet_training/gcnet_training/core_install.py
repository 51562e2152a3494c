"""The core install (``make setup``) against the training install (``make setup-train``).

The training commands (gcnet-dataset, gcnet-train, gcnet-eval, gcnet-export, gcnet-ship, gcnet-make) are
installed by both, but the packages of requirements-train.txt only by the second. Each command
answers ``--help`` without them (their modules import those packages only where a command uses
them), and :func:`training_command` turns the ModuleNotFoundError of a real use into one line
naming the missing package and ``make setup-train`` (exit status 3) instead of a traceback.
"""
from __future__ import annotations

import functools
import sys
from typing import Callable

# top-level packages that only requirements-train.txt brings (and that our code imports)
TRAINING_ONLY = frozenset({"casadi", "torch", "onnx", "dask", "distributed", "sympy"})
SETUP_TRAIN = "make setup-train"
EXIT_NOT_INSTALLED = 3


def missing_training_package(exc: BaseException) -> str | None:
    """The training-only package an ImportError is about, or None (another problem: re-raise)."""
    if not isinstance(exc, ModuleNotFoundError) or not exc.name:
        return None
    root = exc.name.split(".")[0]
    return root if root in TRAINING_ONLY else None


def not_installed_line(prog: str, package: str) -> str:
    """The one line a training command prints in a core venv."""
    return (f"{prog}: error: this needs the training install ({package} is not installed): "
            f"run `{SETUP_TRAIN}`")


def training_command(prog: str) -> Callable[[Callable[..., int]], Callable[..., int]]:
    """Decorate a command's ``main(argv) -> int``: a missing training-only package -> one line, exit 3."""
    def wrap(main: Callable[..., int]) -> Callable[..., int]:
        @functools.wraps(main)
        def guarded(*args, **kwargs) -> int:
            try:
                return main(*args, **kwargs)
            except ModuleNotFoundError as exc:
                package = missing_training_package(exc)
                if package is None:
                    raise
                print(not_installed_line(prog, package), file=sys.stderr)
                return EXIT_NOT_INSTALLED
        return guarded
    return wrap
