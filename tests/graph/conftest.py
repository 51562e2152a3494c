"""Graph tests start real node processes; each run has its own ROS domain (see the launcher)."""
import pytest

from gcnet_controller.models import MODEL_DIR


def require_model(name: str) -> None:
    if not (MODEL_DIR / f"{name}.onnx").is_file():
        pytest.fail(f"shipped model {name}.onnx is missing from {MODEL_DIR}")
