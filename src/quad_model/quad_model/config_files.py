"""Where a package's config file is: its source tree's config/, else an installed share/<package>/config."""
from __future__ import annotations

import os
import sys
from pathlib import Path


def find_config(package: str, file_name: str, module_file: str, error: type[Exception]) -> Path:
    """The first of <source package dir>/config/<file_name>, <sys.prefix>/share/<package>/config/
    and each AMENT_PREFIX_PATH prefix's share/<package>/config that is a file.

    ``module_file``: the calling module's ``__file__`` (its package's source folder holds config/);
    raises ``error`` naming every place looked in."""
    share = Path("share") / package / "config" / file_name
    candidates = [Path(module_file).resolve().parent.parent / "config" / file_name, Path(sys.prefix) / share]
    candidates += [Path(prefix) / share for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)
                   if prefix]
    for path in candidates:
        if path.is_file():
            return path
    raise error(f"{file_name} not found; looked in {[str(c) for c in candidates]}")
