"""gcnet_controller.policy: model validation, evaluation, refusals; the shipped models."""
from __future__ import annotations

import json

import numpy as np
import onnx
import pytest
from onnx import TensorProto, helper, numpy_helper

from gcnet_controller.models import SHIPPED, model_path
from gcnet_controller.policy import REQUIRED_METADATA, GcnetPolicy, ModelError, expected_inputs
from quad_model import hover_command, hover_state
from quad_model.state import NX, NX_ADAPTIVE


def _metadata(variant="nominal", task="hover", w_min=5000.0, w_max=10000.0) -> dict:
    names, units = expected_inputs(variant)
    return {"gcnet_format": "1", "input_names": json.dumps(list(names)),
            "input_units": json.dumps(list(units)), "output_names": json.dumps(["u1", "u2", "u3", "u4"]),
            "variant": variant, "task": task, "scenario": f"{task}_{variant}",
            "rotor_limits": json.dumps({"name": task, "w_min": w_min, "w_max": w_max}),
            "dataset_manifest_sha256": "0" * 64, "test_mse": "1e-4"}


def _write_model(path, n_inputs: int, meta: dict, seed: int = 0):
    """A one-layer sigmoid model x (B, n) -> u (B, 4) built with onnx.helper; returns (W, b)."""
    rng = np.random.default_rng(seed)
    w = (rng.normal(size=(n_inputs, 4)) * 1e-4).astype(np.float32)
    b = rng.normal(size=4).astype(np.float32)
    graph = helper.make_graph(
        [helper.make_node("MatMul", ["x", "W"], ["h"]), helper.make_node("Add", ["h", "b"], ["z"]),
         helper.make_node("Sigmoid", ["z"], ["u"])], "tiny",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, ["batch", n_inputs])],
        [helper.make_tensor_value_info("u", TensorProto.FLOAT, ["batch", 4])],
        initializer=[numpy_helper.from_array(w, "W"), numpy_helper.from_array(b, "b")])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    for k, v in meta.items():
        e = model.metadata_props.add()
        e.key, e.value = k, v
    onnx.save_model(model, str(path))
    return w, b


def test_valid_model_single_and_batch(tmp_path):
    path = tmp_path / "m.onnx"
    w, b = _write_model(path, NX, _metadata())
    pol = GcnetPolicy.load(path, expect_variant="nominal", expect_task="hover", expect_n_inputs=NX)
    assert (pol.n_inputs, pol.variant, pol.task) == (NX, "nominal", "hover")
    assert (pol.limits.w_min, pol.limits.w_max) == (5000.0, 10000.0)
    x = np.random.default_rng(1).normal(size=(7, NX)) * 100
    ref = 1.0 / (1.0 + np.exp(-(x.astype(np.float32) @ w + b)))
    u = pol(x)
    assert u.shape == (7, 4)
    np.testing.assert_allclose(u, ref, atol=1e-6)
    assert pol(x[3]).shape == (4,)
    np.testing.assert_allclose(pol(x[3]), ref[3], atol=1e-6)


@pytest.mark.parametrize("key", REQUIRED_METADATA)
def test_missing_metadata_key_is_refused(tmp_path, key):
    meta = _metadata()
    del meta[key]
    path = tmp_path / "m.onnx"
    _write_model(path, NX, meta)
    with pytest.raises(ModelError, match=key):
        GcnetPolicy.load(path)


def test_wrong_number_of_inputs_is_refused(tmp_path):
    path = tmp_path / "m.onnx"
    _write_model(path, NX_ADAPTIVE, _metadata("nominal"))   # graph takes 19, metadata says nominal
    with pytest.raises(ModelError, match="must take 16 inputs"):
        GcnetPolicy.load(path)
    ok = tmp_path / "ok.onnx"
    _write_model(ok, NX_ADAPTIVE, _metadata("adaptive"))
    with pytest.raises(ModelError, match="expected 16"):
        GcnetPolicy.load(ok, expect_n_inputs=NX)


def test_mismatched_expectations_are_refused(tmp_path):
    path = tmp_path / "m.onnx"
    _write_model(path, NX_ADAPTIVE, _metadata("adaptive", "waypoint", 3000.0, 12000.0))
    with pytest.raises(ModelError, match="variant is 'adaptive', expected 'nominal'"):
        GcnetPolicy.load(path, expect_variant="nominal")
    with pytest.raises(ModelError, match="task is 'waypoint', expected 'hover'"):
        GcnetPolicy.load(path, expect_task="hover")
    from quad_model import RotorLimits
    with pytest.raises(ModelError, match="rotor limits"):
        GcnetPolicy.load(path, expect_limits=RotorLimits(5000.0, 10000.0))


def test_wrong_input_names_are_refused(tmp_path):
    meta = _metadata()
    names = json.loads(meta["input_names"])
    names[0], names[1] = names[1], names[0]
    meta["input_names"] = json.dumps(names)
    path = tmp_path / "m.onnx"
    _write_model(path, NX, meta)
    with pytest.raises(ModelError, match="input_names"):
        GcnetPolicy.load(path)


def test_non_finite_or_misshaped_input_raises(tmp_path):
    path = tmp_path / "m.onnx"
    _write_model(path, NX, _metadata())
    pol = GcnetPolicy.load(path)
    x = np.zeros((3, NX))
    x[1, 13] = np.nan
    with pytest.raises(ValueError, match="non-finite.*w2"):
        pol(x)
    with pytest.raises(ValueError, match="non-finite"):
        pol(np.full(NX, np.inf))
    with pytest.raises(ValueError, match="non-finite"):
        pol(np.full(NX, 1e300))        # overflows float32: garbage, not a command
    with pytest.raises(ValueError, match="shape"):
        pol(np.zeros(NX + 1))


def test_not_a_model_file(tmp_path):
    with pytest.raises(ModelError, match="no model file"):
        GcnetPolicy.load(tmp_path / "absent.onnx")
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not onnx")
    with pytest.raises(ModelError, match="cannot load"):
        GcnetPolicy.load(bad)


def test_model_path_unknown_name():
    with pytest.raises(FileNotFoundError, match="no shipped model 'hover_fast'"):
        model_path("hover_fast")


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_model_loads_and_hovers(params, name):
    """Each shipped model validates against its scenario and, at the target, commands ~hover."""
    task, variant = name.split("_")
    lim = params.limits("hover" if task == "hover" else "waypoint")
    pol = GcnetPolicy.load(model_path(name), expect_variant=variant, expect_task=task,
                           expect_limits=lim)
    assert pol.test_mse < 3e-3
    x = hover_state(params)
    if pol.adaptive:
        x = np.concatenate([x, np.zeros(3)])
    u = pol(x)
    assert np.all((u >= 0.0) & (u <= 1.0))
    if task == "hover":
        # resting at the target, the optimal command is the hover command
        np.testing.assert_allclose(u, hover_command(params, lim), atol=0.03)


def test_the_per_tick_path_equals_the_batch_call_and_refuses_the_same():
    p = GcnetPolicy.load("src/gcnet_controller/gcnet_controller/models/hover_adaptive.onnx")
    xs = np.random.default_rng(0).standard_normal((50, p.n_inputs))
    xs[:, 12:16] = 7000.0 + 100.0 * xs[:, 12:16]
    for x in xs:
        np.testing.assert_array_equal(p.one(x), p(x))
    for bad in (np.nan, np.inf, 1e300):   # 1e300 overflows float32: refused as non-finite
        x = xs[0].copy()
        x[3] = bad
        with pytest.raises(ValueError, match=r"non-finite policy input in \['vx'\]"):
            p.one(x)
