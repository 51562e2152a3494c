"""Shared fixtures: the project's Bebop parameters, a constant-command G&CNet model."""
import json

import numpy as np
import pytest

from quad_model import load_params


@pytest.fixture(scope="session")
def params():
    return load_params()


def _constant_model(path, u_const: float, variant="nominal", task="hover", lim=(5000.0, 10000.0)):
    """An ONNX model with the full metadata that always commands u_const on every rotor."""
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
    for k, v in meta.items():
        e = model.metadata_props.add()
        e.key, e.value = k, v
    onnx.save_model(model, str(path))
    return GcnetPolicy.load(path)



@pytest.fixture(scope="session")
def constant_model():
    """constant_model(path, u_const, variant, task, lim) -> GcnetPolicy of a valid model file
    that commands u_const on every rotor whatever its input."""
    return _constant_model
