"""Shared fixtures: the project's Bebop parameters, a constant-command G&CNet model."""
import json

import numpy as np
import pytest

from quad_model import load_params


@pytest.fixture(scope="session")
def params():
    return load_params()


def _constant_model(path, u_const: float, variant="nominal", task="hover", lim=(5000.0, 10000.0),
                    vehicle: str | None = None, vehicle_hash: str | None = None):
    """An ONNX model with the full metadata that always commands u_const on every rotor;
    ``vehicle`` / ``vehicle_hash``: the metadata's (None: no such key, as the shipped models)."""
    from onnx import TensorProto, helper, numpy_helper

    import onnx

    from gcnet_controller.policy import GcnetPolicy, expected_inputs

    names, units = expected_inputs(variant)
    n = len(names)
    logit = float(np.log(u_const / (1.0 - u_const)))
    graph = helper.make_graph(
        [helper.make_node("MatMul", ["x", "W"], ["h"]), helper.make_node("Add", ["h", "b"], ["z"]),
         helper.make_node("Sigmoid", ["z"], ["u"])], "const",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, ["batch", n])],
        [helper.make_tensor_value_info("u", TensorProto.FLOAT, ["batch", 4])],
        initializer=[numpy_helper.from_array(np.zeros((n, 4), np.float32), "W"),
                     numpy_helper.from_array(np.full(4, logit, np.float32), "b")])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    meta = {"gcnet_format": "1", "input_names": json.dumps(list(names)),
            "input_units": json.dumps(list(units)), "output_names": json.dumps(["u1", "u2", "u3", "u4"]),
            "variant": variant, "task": task, "scenario": f"{task}_{variant}",
            "rotor_limits": json.dumps({"name": task, "w_min": lim[0], "w_max": lim[1]}),
            "dataset_manifest_sha256": "0" * 64, "test_mse": "0"}
    meta.update({k: v for k, v in (("vehicle", vehicle), ("vehicle_hash", vehicle_hash)) if v is not None})
    for k, v in meta.items():
        e = model.metadata_props.add()
        e.key, e.value = k, v
    onnx.save_model(model, str(path))
    return GcnetPolicy.load(path)



@pytest.fixture(scope="session")
def constant_model():
    """constant_model(path, u_const, variant, task, lim, vehicle, vehicle_hash) -> GcnetPolicy of a
    valid model file that commands u_const on every rotor whatever its input."""
    return _constant_model


# The modules with the longest tests (~10-30 s each on 2 cores), started first so that no worker
# is left with one of them at the end while the other idles. make test runs pytest-xdist with
# --dist loadscope: a module's tests run on one worker, so that its module-scoped fixtures (a
# 20 s flight, a dataset) are made once, not once per worker. (Finer --dist loadgroup did not
# group anything with pytest 9.2 and pytest-xdist 3.8 here.)
SLOW_FIRST = (
    "tests/graph/test_flight_graph.py",
    "tests/faults/test_fault_matrix.py",
    "tests/faults/test_launcher_signals.py",
    "tests/e2e/test_colcon_build.py",
    "tests/graph/test_replay_and_recorder.py",
    "tests/graph/test_parallel_experiments.py",
    "tests/unit/test_newcomer.py",
    "tests/unit/test_gaps.py",
)


def pytest_collection_modifyitems(config, items):
    """The slowest modules first (see SLOW_FIRST)."""
    def rank(item) -> int:
        return next((i for i, p in enumerate(SLOW_FIRST) if item.nodeid.startswith(p)), len(SLOW_FIRST))

    items.sort(key=rank)   # stable: collection order within a rank


@pytest.fixture
def ros_domain():
    """A ROS domain id of its own for a test that starts nodes by hand, held (as the launcher holds
    one per run) so that no flight of another worker or sweep lands in it."""
    from flight_bringup.launcher import DomainLease

    lease = DomainLease()
    yield lease.domain
    lease.release()
