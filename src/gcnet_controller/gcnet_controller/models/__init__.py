"""The shipped G&CNet models (ONNX, with a model card each)."""
from __future__ import annotations

from pathlib import Path

MODEL_DIR = Path(__file__).resolve().parent
SHIPPED = ("hover_nominal", "hover_adaptive", "waypoint_adaptive")


def model_path(name: str) -> Path:
    """A shipped model's name (e.g. 'hover_nominal') or a path to an .onnx file -> its path."""
    p = Path(name)
    if p.suffix == ".onnx":
        if not p.is_file():
            raise FileNotFoundError(f"no model file at {p}")
        return p
    path = MODEL_DIR / f"{name}.onnx"
    if not path.is_file():
        known = sorted(f.stem for f in MODEL_DIR.glob("*.onnx"))
        raise FileNotFoundError(f"no shipped model {name!r}; shipped: {known or 'none yet'}")
    return path
