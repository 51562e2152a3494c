"""The C export of the G&CNets (gcnet_controller.c_export, c_backend, gcnet-export --c): the
generated C against ONNX Runtime on each shipped model's training box, its strict build, the
committed files against the command, the onboard example, refusals."""
from __future__ import annotations

import ctypes
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from onnx import TensorProto, helper, numpy_helper

from gcnet_controller import c_export, onnx_reader
from gcnet_controller.c_backend import CNetwork
from gcnet_controller.models import MODEL_DIR, SHIPPED, model_path
from gcnet_controller.policy import GcnetPolicy, ModelError, expected_inputs
from gcnet_training.export import main as export_main
from gcnet_training.model_card import main as ship_main
from gcnet_training.scenarios import load_ocp_scenario
from quad_model import load_params
from quad_model.trim import hover_rpm

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent
STRICT = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]
N_BOX = 100_000
CC = shutil.which("cc") or shutil.which("gcc")

needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler on PATH")


def _ort(path) -> ort.InferenceSession:
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    return ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])


def _box(name: str, n: int = N_BOX, seed: int = 7) -> np.ndarray:
    """(n, n_inputs) float32 states drawn uniformly from the model's training box."""
    meta = {p.key: p.value for p in onnx.load(str(model_path(name))).metadata_props}
    return load_ocp_scenario(meta["scenario"]).sample_uniform(np.random.default_rng(seed), n).astype(np.float32)


def _strict_library(h: Path, c: Path, tmp: Path, extra: tuple[str, ...] = ()) -> ctypes.CDLL:
    """The exported files as written, built with the strict flags into a library with a batch
    loop around the two API functions (the driver is the test's, not the export's)."""
    ex_name = c_export.c_name(c.stem)
    M = f"GCNET_{ex_name.upper()}"
    drv = tmp / f"drive_{c.stem}.c"
    drv.write_text(f"""#include "{h.name}"
void drive(const float *x, float *u, long n, int rpm)
{{
  long r;
  for (r = 0; r < n; ++r) {{
    if (rpm) gcnet_{ex_name}_rpm(x + r * {M}_N_IN, u + 4 * r);
    else gcnet_{ex_name}(x + r * {M}_N_IN, u + 4 * r);
  }}
}}
""")
    so = tmp / f"lib_{c.stem}{'_fma' if extra else ''}.so"
    r = subprocess.run([CC, *STRICT, *extra, "-fPIC", "-shared", f"-I{h.parent}", "-o", str(so), str(drv), str(c),
                        "-lm"], capture_output=True, text=True)
    assert r.returncode == 0, f"strict build failed:\n{r.stderr}"
    dll = ctypes.CDLL(str(so))
    dll.drive.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_long, ctypes.c_int]
    return dll


def _drive(dll, x: np.ndarray, rpm: bool = False) -> np.ndarray:
    x = np.ascontiguousarray(x, dtype=np.float32)
    u = np.empty((len(x), 4), dtype=np.float32)
    dll.drive(x.ctypes.data, u.ctypes.data, len(x), int(rpm))
    return u


@pytest.mark.parametrize("name", SHIPPED)
def test_reader_reads_what_the_onnx_package_reads(name):
    """The onnx-free reader (the node's core install has no onnx) gives the onnx package's graph."""
    path = model_path(name)
    ours, ref = onnx_reader.read(path), onnx.load(str(path))
    assert ours.metadata == {p.key: p.value for p in ref.metadata_props}
    assert ours.opsets == {o.domain: o.version for o in ref.opset_import} and ours.ir_version == ref.ir_version
    inits = {t.name: numpy_helper.to_array(t) for t in ref.graph.initializer}
    assert ours.initializers.keys() == inits.keys()
    for k, v in inits.items():
        assert ours.initializers[k].shape == v.shape and ours.initializers[k].dtype == v.dtype, k
        np.testing.assert_array_equal(ours.initializers[k].view(np.uint32), v.view(np.uint32))
    assert len(ours.nodes) == len(ref.graph.node)
    for a, b in zip(ours.nodes, ref.graph.node):
        assert (a.op_type, a.inputs, a.outputs, a.name) == (b.op_type, list(b.input), list(b.output), b.name)
        assert a.attrs == {at.name: helper.get_attribute_value(at) for at in b.attribute}
    dims = lambda vi: tuple(d.dim_value if d.HasField("dim_value") else d.dim_param  # noqa: E731
                            for d in vi.type.tensor_type.shape.dim)
    assert [(i.name, i.shape) for i in ours.inputs] == [(i.name, dims(i)) for i in ref.graph.input]
    assert [(o.name, o.shape) for o in ours.outputs] == [(o.name, dims(o)) for o in ref.graph.output]


@needs_cc
@pytest.mark.parametrize("name", SHIPPED)
def test_c_equals_onnxruntime_on_the_training_box(name, tmp_path):
    """100,000 states of the model's training box: the exported files as `gcnet-export --c`
    writes them, built with -Werror (unfused, and with GCNET_USE_FMA), and the node's library
    (both variants) against ONNX Runtime: max |du| <= 1e-5, u in [0, 1]; the unfused build is
    the library's plain variant bit for bit, and with fused multiply-adds both are ONNX
    Runtime's bits (clamped to [0, 1])."""
    x = _box(name)
    u_ort = _ort(model_path(name)).run(None, {"x": x})[0]
    assert export_main(["--c", str(model_path(name)), "--out", str(tmp_path)]) == 0
    h, c = tmp_path / f"{name}.h", tmp_path / f"{name}.c"
    u_strict = _drive(_strict_library(h, c, tmp_path), x)
    u_strict_fma = _drive(_strict_library(h, c, tmp_path, ("-DGCNET_USE_FMA=1",)), x)
    pol = GcnetPolicy.load(model_path(name), backend="c")
    net: CNetwork = pol._c
    assert pol.backend == "c"
    results = {"strict": u_strict, "strict fma": u_strict_fma}
    for v in ("plain", "fused") if net.has_fused else ("plain",):
        net.select(v)
        results[v] = net.batch(x)
    for label, u in results.items():
        err = float(np.max(np.abs(u - u_ort)))
        assert err <= 1e-5, f"{name} {label}: max |du| {err:.2e} against ONNX Runtime"
        assert np.all((u >= 0.0) & (u <= 1.0)), label
    np.testing.assert_array_equal(results["strict"], results["plain"])
    if net.has_fused:   # an FMA CPU: the fused order of operations is ONNX Runtime's own
        # but for ONNX Runtime's sigmoid passing 1 by an ulp (1.0000001 at 1 of 400,000 outputs of
        # hover_adaptive's box): the C clamps u to [0, 1]
        want = np.minimum(u_ort, np.float32(1.0))
        np.testing.assert_array_equal(results["fused"], want)
        np.testing.assert_array_equal(results["strict fma"], want)
    # and the unfused sums do differ somewhere: the comparison above can tell them apart
    assert np.any(results["plain"] != u_ort)


@needs_cc
def test_rpm_entry_point_is_the_policy_rotor_mapping(tmp_path):
    """gcnet_<name>_rpm gives limits.to_rpm(u) of the same u, to the bit (float32 as numpy)."""
    name = "waypoint_adaptive"
    h, c = c_export.export(model_path(name)).write(tmp_path)
    dll = _strict_library(h, c, tmp_path)
    x = _box(name, 2000)
    u, rpm = _drive(dll, x), _drive(dll, x, rpm=True)
    lim = GcnetPolicy.load(model_path(name)).limits
    assert (lim.w_min, lim.w_max) == (3000.0, 12000.0)
    np.testing.assert_array_equal(rpm, lim.to_rpm(u))
    assert rpm.min() >= 3000.0 and rpm.max() <= 12000.0 and rpm.std() > 100.0


@pytest.mark.parametrize("name", SHIPPED)
def test_committed_c_files_and_card_section_are_what_gcnet_ship_writes(name, tmp_path):
    """models/<name>.h, .c and the card's C section: `gcnet-ship --c-only` writes them again,
    byte for byte (they are made by the command, never by hand)."""
    for suffix in (".onnx", ".md"):
        shutil.copyfile(MODEL_DIR / f"{name}{suffix}", tmp_path / f"{name}{suffix}")
    assert ship_main(["--name", name, "--c-only", "--models-dir", str(tmp_path)]) == 0
    for suffix in (".h", ".c", ".md"):
        fresh, committed = (tmp_path / f"{name}{suffix}").read_bytes(), (MODEL_DIR / f"{name}{suffix}").read_bytes()
        assert fresh == committed, (f"models/{name}{suffix} is not what the command writes: "
                                    f".venv/bin/gcnet-ship --name {name} --c-only")
    card = (MODEL_DIR / f"{name}.md").read_text()
    assert "## On a flight controller (C export)" in card
    assert "**estimate**" in card and "Cortex-M4F" in card and "Cortex-A9" in card


def test_header_documents_inputs_vehicle_limits_and_costs():
    ex = c_export.export(model_path("hover_adaptive"))
    names, units = expected_inputs("adaptive")
    for i, (n, u) in enumerate(zip(names, units)):
        line = next(ln for ln in ex.header.splitlines() if ln.startswith(f" *   x[{i:2d}] "))
        assert f" {n} " in line and f" {u} " in line and c_export.INPUT_MEANING[n] in line
    assert "Parrot Bebop 1" in ex.header and '"hover"' in ex.header and "5000..10000 rpm" in ex.header
    # 19x120 + 2 x 120x120 + 120x4 multiply-adds; weights and biases and the normalization as float32
    assert ex.net.macs == 19 * 120 + 2 * 120 * 120 + 120 * 4
    n_floats = ex.net.macs + 3 * 120 + 4 + 2 * 19
    assert ex.net.flash_bytes == 4 * n_floats
    assert f"{ex.net.macs:,} multiply-adds" in ex.header and f"{ex.net.flash_bytes:,} bytes" in ex.header
    assert ex.net.ram_bytes == 4 * (2 * 120 + 120)     # two activation buffers and the index list
    assert "#define GCNET_HOVER_ADAPTIVE_N_IN 19" in ex.header
    assert "#include" not in ex.source.replace('#include "hover_adaptive.h"', "").replace("#include <math.h>", "")
    # no allocation, and no state: every file-scope static is a const (functions aside)
    assert "alloc" not in ex.source
    statics = [ln for ln in ex.source.splitlines() if ln.startswith("static ") and "(" not in ln]
    assert statics and all(ln.startswith("static const float ") for ln in statics)


def _gcnet_model(path: Path, nodes, inits: dict, n_in: int = 16, meta_over: dict | None = None) -> Path:
    """A G&CNet-shaped ONNX file (x (B, 16) -> u (B, 4)) of the given nodes, full metadata."""
    names, units = expected_inputs("nominal")
    graph = helper.make_graph(nodes, "t", [helper.make_tensor_value_info("x", TensorProto.FLOAT, ["batch", n_in])],
                              [helper.make_tensor_value_info("u", TensorProto.FLOAT, ["batch", 4])],
                              initializer=[numpy_helper.from_array(np.asarray(v, np.float32), k)
                                           for k, v in inits.items()])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    meta = {"gcnet_format": "1", "input_names": json.dumps(list(names)), "input_units": json.dumps(list(units)),
            "output_names": json.dumps(["u1", "u2", "u3", "u4"]), "variant": "nominal", "task": "hover",
            "scenario": "hover_nominal", "rotor_limits": json.dumps({"name": "hover", "w_min": 5000.0, "w_max": 10000.0}),
            "dataset_manifest_sha256": "0" * 64, "test_mse": "1e-4", **(meta_over or {})}
    for k, v in meta.items():
        e = model.metadata_props.add()
        e.key, e.value = k, v
    onnx.save_model(model, str(path))
    return path


@needs_cc
def test_every_supported_operator_computes_what_onnxruntime_computes(tmp_path):
    """One graph with each operator the exporter writes (constant operands as vectors, scalars,
    first or second; two activations; Gemm with alpha, beta and B untransposed; MatMul; a
    Constant node; Identity), through the policy's C backend, against ONNX Runtime."""
    rng = np.random.default_rng(3)
    r = lambda *s: rng.normal(size=s).astype(np.float32)  # noqa: E731
    nodes = [
        helper.make_node("Sub", ["x", "mu"], ["a"]), helper.make_node("Div", ["a", "sd"], ["b"]),
        helper.make_node("Gemm", ["b", "W1", "c1"], ["g1"], alpha=0.75, beta=1.5),            # B (16, 24)
        helper.make_node("LeakyRelu", ["g1"], ["l1"], alpha=0.1),
        helper.make_node("Constant", [], ["two"], value=numpy_helper.from_array(np.float32(2.0).reshape(()), "two")),
        helper.make_node("Mul", ["l1", "two"], ["m1"]), helper.make_node("Sub", ["one", "m1"], ["s1"]),
        helper.make_node("Tanh", ["s1"], ["t1"]), helper.make_node("Add", ["t1", "l1"], ["r1"]),
        helper.make_node("MatMul", ["r1", "W2"], ["g2"]), helper.make_node("Add", ["g2", "c2"], ["g2b"]),
        helper.make_node("Relu", ["g2b"], ["h2"]), helper.make_node("Identity", ["h2"], ["h2i"]),
        helper.make_node("Gemm", ["h2i", "W3", "c3"], ["z"], transB=1), helper.make_node("Sigmoid", ["z"], ["u"]),
    ]
    inits = {"mu": r(16), "sd": np.abs(r(16)) + 0.5, "W1": r(16, 24), "c1": r(1, 24), "one": np.float32(1.0),
             "W2": r(24, 20) * 0.5, "c2": r(20), "W3": r(4, 20), "c3": r(4)}
    path = _gcnet_model(tmp_path / "ops.onnx", nodes, inits)
    x = rng.normal(size=(5000, 16)).astype(np.float32) * 3.0
    ref = _ort(path).run(None, {"x": x})[0]
    pol = GcnetPolicy.load(path, backend="c")
    u = pol(x)
    assert float(np.max(np.abs(u - ref))) <= 1e-5
    assert ref.std() > 0.05   # the graph is not a constant: the comparison means something
    h, c = c_export.export(path).write(tmp_path)
    np.testing.assert_allclose(_drive(_strict_library(h, c, tmp_path), x), ref, atol=1e-5, rtol=0)


def test_an_unsupported_operator_is_refused_in_one_line(tmp_path):
    nodes = [helper.make_node("MatMul", ["x", "W"], ["h"]), helper.make_node("Softmax", ["h"], ["u"], axis=1)]
    path = _gcnet_model(tmp_path / "soft.onnx", nodes, {"W": np.zeros((16, 4))})
    r = subprocess.run([BIN / "gcnet-export", "--c", str(path), "--out", str(tmp_path / "c")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and r.stdout == ""
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "operator Softmax" in r.stderr and "not supported by the C export" in r.stderr
    assert not (tmp_path / "c" / "soft.c").exists()
    with pytest.raises(ModelError, match="backend c: .*operator Softmax"):
        GcnetPolicy.load(path, backend="c")
    auto = GcnetPolicy.load(path, backend="auto")   # flies on onnxruntime, and says why
    assert auto.backend == "onnx"
    assert ("operator Softmax" if CC else "no C compiler") in auto.backend_note


def test_both_backends_make_the_same_metadata_checks(tmp_path):
    nodes = [helper.make_node("MatMul", ["x", "W"], ["h"]), helper.make_node("Sigmoid", ["h"], ["u"])]
    bad = _gcnet_model(tmp_path / "bad.onnx", nodes, {"W": np.zeros((16, 4))}, meta_over={"task": "landing"})
    msgs = set()
    for backend in ("onnx", "c", "auto"):
        with pytest.raises(ModelError) as exc:
            GcnetPolicy.load(bad, backend=backend)
        msgs.add(str(exc.value))
    assert len(msgs) == 1 and "task 'landing'" in msgs.pop()
    with pytest.raises(ModelError, match="backend 'tpu' is not one of"):
        GcnetPolicy.load(model_path("hover_nominal"), backend="tpu")


@needs_cc
def test_the_per_tick_call_equals_the_batch_call_and_refuses_the_same():
    p = GcnetPolicy.load(model_path("hover_adaptive"), backend="c")
    o = GcnetPolicy.load(model_path("hover_adaptive"))
    xs = _box("hover_adaptive", 200).astype(np.float64)
    for x in xs:
        np.testing.assert_array_equal(p.one(x), p(x))
        if p._c.variant == "fused":
            np.testing.assert_array_equal(p.one(x), o.one(x))
    assert p.one(xs[0]).dtype == np.float32 and p.one(xs[0]).shape == (4,)
    for bad in (np.nan, np.inf, 1e300):
        x = xs[0].copy()
        x[3] = bad
        with pytest.raises(ValueError, match=r"non-finite policy input in \['vx'\]"):
            p.one(x)
    with pytest.raises(ValueError):
        p.one(np.zeros(5))


@needs_cc
def test_onboard_example_builds_and_flies_the_network(tmp_path):
    """examples/onboard: make builds it with -Werror; fed states on stdin it writes the rotor
    speeds the policy commands (its float32 relative state against the node's float64 one:
    within 0.05 rpm), and the hover trim with 'failsafe' for a state with a NaN."""
    exe = tmp_path / "onboard"
    r = subprocess.run(["make", "-s", "-C", str(ROOT / "examples" / "onboard"), f"OUT={exe}"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    p = load_params()
    rng = np.random.default_rng(11)
    states = np.zeros((40, 16))
    states[:, 0:3] = rng.uniform(-2, 2, (40, 3)) + [0.0, 0.0, -1.5]
    states[:, 3:6] = rng.uniform(-0.5, 0.5, (40, 3))
    states[:, 6:9] = rng.uniform(-0.3, 0.3, (40, 3))
    states[:, 9:12] = rng.uniform(-0.5, 0.5, (40, 3))
    states[:, 12:16] = rng.uniform(6000, 9000, (40, 4))
    states = states.astype(np.float32).astype(np.float64)    # what the text carries exactly
    bad = states[0].copy()
    bad[7] = np.nan
    text = "\n".join(" ".join(repr(float(v)) for v in s) for s in [*states, bad]) + "\n"
    run = subprocess.run([str(exe)], input=text, capture_output=True, text=True, timeout=30)
    assert run.returncode == 0, run.stderr
    lines = run.stdout.strip().splitlines()
    assert len(lines) == 41
    got = np.array([[float(v) for v in ln.split()[:4]] for ln in lines[:40]])
    pol = GcnetPolicy.load(model_path("hover_nominal"))
    rel = states.copy()
    rel[:, 0:3] -= [0.0, 0.0, -1.5]
    want = pol.limits.to_rpm(pol(rel))
    np.testing.assert_allclose(got, want, atol=0.05, rtol=0)
    assert np.ptp(got) > 1000.0                  # commands that depend on the state
    assert lines[40].endswith("failsafe")
    np.testing.assert_allclose([float(v) for v in lines[40].split()[:4]], hover_rpm(p), atol=0.01)
