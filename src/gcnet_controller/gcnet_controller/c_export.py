"""A G&CNet's ONNX graph as dependency-free C99: what a flight controller compiles.

``export(model.onnx)`` walks the graph node by node (``onnx_reader``, no ``onnx`` package) and
writes each node as C loops over fixed-size float arrays, its weights as ``static const float``:

    void gcnet_<name>(const float x[GCNET_<NAME>_N_IN], float u[4]);       raw state -> u in [0, 1]
    void gcnet_<name>_rpm(const float x[GCNET_<NAME>_N_IN], float rpm[4]); -> w_min + (w_max - w_min) u

No allocation, no static mutable data (re-entrant), nothing but ``<math.h>`` (and only for
``tanhf`` where a graph has a Tanh). The header's comment lists every input with its unit and
frame, the vehicle, the rotor limits, the multiply-adds and the flash and RAM bytes.

The arithmetic is the graph's, in ONNX Runtime's order: a Gemm output is the sum over its
inputs taken in order from 0, then its bias; Sub and Div are elementwise IEEE operations; the
Sigmoid is the rational approximation ONNX Runtime's CPU kernels evaluate (MLAS, after Eigen;
within 2.2e-7 of 1/(1+exp(-z)), no libm). With the multiply-adds fused (``GCNET_USE_FMA``, as
ONNX Runtime's x86-64 and ARM64 kernels fuse them) the outputs are ONNX Runtime's bit for bit;
unfused (the default: the same bits from every C99 compiler that does not contract) within
5e-6 (2.4-4.9e-6 at most over 100,000 states of each shipped model's training box,
``tests/unit/test_c_export.py``). u is clamped to [0, 1], which ONNX Runtime's own sigmoid
passes by an ulp now and then.

Supported operators: see SUPPORTED; any other is refused with one line naming it.
"""
from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import onnx_reader
from .metadata import LEGACY_VEHICLE_TEXT, check_metadata
from .onnx_reader import OnnxModel

SUPPORTED = ("Add", "Constant", "Div", "Gemm", "Identity", "LeakyRelu", "MatMul", "Mul", "Relu",
             "Sigmoid", "Sub", "Tanh")
N_OUT = 4
#: the vehicle every shipped model was trained for, unless the model's metadata names another (what
#: an earlier gcnet-export wrote as metadata ``vehicle``; policy.model_vehicle reads it as the Bebop)
GENERATOR = "gcnet_controller.c_export"

# What each input of a G&CNet means; x is the state relative to the target (docs/model.md frames)
INPUT_MEANING = {
    "x": "position north of the target (NED)", "y": "position east of the target (NED)",
    "z": "position below the target (NED, z down)",
    "vx": "velocity north (NED)", "vy": "velocity east (NED)", "vz": "velocity down (NED)",
    "phi": "roll, ZYX Euler (R = Rz(psi) Ry(theta) Rx(phi), body FRD to NED)",
    "theta": "pitch, ZYX Euler", "psi": "yaw minus the target's yaw, wrapped to [-pi, pi]",
    "p": "body rate about FRD x (forward)", "q": "body rate about FRD y (right)",
    "r": "body rate about FRD z (down)",
    "w1": "measured speed of rotor 1, front-left", "w2": "measured speed of rotor 2, front-right",
    "w3": "measured speed of rotor 3, back-right", "w4": "measured speed of rotor 4, back-left",
    "Mx_ext": "unmodelled moment about FRD x (moment estimator)",
    "My_ext": "unmodelled moment about FRD y (moment estimator)",
    "Mz_ext": "unmodelled moment about FRD z (moment estimator)",
}

# Estimated cycles per multiply-add of the dense loops below (four inputs at a time: per
# multiply-add one weight load and a multiply-add, the output's load and store and the loop's
# share spread over four), for the model card's time estimates: assumptions, not measurements.
CPU_ESTIMATES = {
    "Cortex-M4F at 168 MHz (STM32F4)": (
        168e6, 3.5, 5.0, "single-issue FPU: a VLDR of the weight (flash through the ART "
        "accelerator) and a VMUL + VADD or VFMA per multiply-add, the output's VLDR/VSTR and the "
        "loop every four"),
    "Cortex-A9 at 1 GHz (the Bebop's dual-core Parrot P7; the clock assumed)": (
        1e9, 2.0, 4.0, "VFPv3 (ARMv7 NEON is not IEEE, so compilers do not vectorize these float "
        "loops), loads issued beside the FP pipe, weights streamed from the caches"),
}


class UnsupportedModel(ValueError):
    """The graph cannot be written as C by this exporter (one line naming what and where)."""


def c_name(stem: str) -> str:
    """A model file's stem -> the C identifier part of its API (lower case, [a-z0-9_])."""
    s = re.sub(r"[^0-9a-zA-Z_]", "_", stem).lower()
    return f"m_{s}" if not s or s[0].isdigit() else s


def c_float(v: float) -> str:
    """A float32 literal that reads back to the same float32 (shortest round-trip digits)."""
    f = np.float32(v)
    if not np.isfinite(f):
        raise UnsupportedModel(f"non-finite constant {f}")
    s = str(f)
    return s + "f"


@dataclass
class _Buf:
    name: str        # C array name: x (input), u (output), b0, b1, ... (stack)
    size: int = 0    # floats (stack buffers: the largest tensor they hold)


@dataclass
class _Step:
    """One ONNX node written as C: ``kind`` and the C names it reads and writes."""

    kind: str                    # gemm, binary, unary
    node: str                    # the ONNX node's op and name, for the comment
    out: _Buf
    width: int
    a: _Buf | None = None        # dynamic operand
    b: _Buf | None = None        # second dynamic operand (binary of two activations)
    op: str = ""                 # binary: + - * / ; unary: relu, leaky, sigmoid, tanh, copy
    const: str | None = None     # binary: C name of a constant vector, or a literal scalar
    const_vector: bool = False
    const_first: bool = False    # binary: constant op activation (e.g. 1 - x)
    k: int = 0                   # gemm: inputs
    weight: str = ""             # gemm: C name of the [k][n] matrix
    bias: str | None = None      # gemm: C name of the (n,) bias (beta already applied)
    alpha: float = 1.0
    leak: float = 0.0


@dataclass
class Network:
    """A G&CNet lowered to C steps, with its constants and costs."""

    name: str                                   # C identifier part (gcnet_<name>)
    n_in: int
    steps: list[_Step]
    consts: list[tuple[str, np.ndarray, str]]   # (C name, float32 array as emitted, what it is)
    bufs: list[_Buf]
    macs: int = 0
    other_flops: int = 0                        # bias adds, elementwise ops
    activations: dict = field(default_factory=dict)   # relu/sigmoid/tanh -> count

    @property
    def flash_bytes(self) -> int:
        """Bytes of the static const data (weights and constant vectors)."""
        return int(sum(a.size for _, a, _ in self.consts) * 4)

    @property
    def ram_bytes(self) -> int:
        """Bytes of stack the activation buffers and the layers' index list take (no static RAM)."""
        k_max = max((s.k for s in self.steps if s.kind == "gemm"), default=0)
        return int(sum(b.size for b in self.bufs) * 4 + k_max * 4)

    @property
    def uses_logistic(self) -> bool:
        return any(s.op == "sigmoid" for s in self.steps)

    @property
    def uses_tanh(self) -> bool:
        return any(s.op == "tanh" for s in self.steps)


def _vector(arr: np.ndarray, width: int, what: str) -> np.ndarray | float:
    """A constant operand broadcast against a (batch, width) activation: a scalar or (width,)."""
    a = np.asarray(arr)
    if a.dtype != np.float32:
        raise UnsupportedModel(f"{what} is {a.dtype}, the C export takes float32 constants")
    if a.size == 1:
        return float(a.reshape(()))
    if a.shape in ((width,), (1, width)):
        return a.reshape(width)
    raise UnsupportedModel(f"{what} has shape {list(a.shape)}, which does not broadcast along the "
                           f"{width} features of one state")


def lower(model: OnnxModel, name: str, path: str = "model") -> Network:
    """Walk the graph in its (topological) node order -> Network; UnsupportedModel says why not."""
    for n in model.nodes:
        if n.domain not in ("", "ai.onnx") or n.op_type not in SUPPORTED:
            op = n.op_type if n.domain in ("", "ai.onnx") else f"{n.domain}.{n.op_type}"
            where = n.name or (n.outputs[0] if n.outputs else "?")
            raise UnsupportedModel(f"{path}: operator {op} (node {where!r}) is not "
                                   f"supported by the C export; it writes {', '.join(SUPPORTED)}")
    if len(model.inputs) != 1 or len(model.outputs) != 1:
        raise UnsupportedModel(f"{path}: the C export needs one input and one output tensor, the graph "
                               f"has {len(model.inputs)} and {len(model.outputs)}")
    xin, uout = model.inputs[0], model.outputs[0]
    if len(xin.shape) != 2 or not isinstance(xin.shape[1], int) or xin.shape[1] < 1:
        raise UnsupportedModel(f"{path}: input shape {list(xin.shape)} is not (batch, n_inputs)")
    if xin.elem_type != onnx_reader.FLOAT:
        raise UnsupportedModel(f"{path}: input {xin.name!r} is not float32")
    n_in = xin.shape[1]
    consts: dict[str, np.ndarray] = dict(model.initializers)
    width: dict[str, int] = {xin.name: n_in}
    alias: dict[str, str] = {}
    uses: dict[str, int] = {}
    for i, n in enumerate(model.nodes):
        for t in n.inputs:
            uses[t] = i
    out_name = uout.name
    uses[out_name] = len(model.nodes)

    def resolve(t: str) -> str:
        while t in alias:
            t = alias[t]
        return t

    x_buf, u_buf = _Buf("x", n_in), _Buf("u", N_OUT)
    buf_of: dict[str, _Buf] = {xin.name: x_buf}
    live: dict[str, set[str]] = {}          # stack buffer -> the tensors in it still to be read
    free: list[_Buf] = []
    bufs: list[_Buf] = []
    last = dict(uses)                       # tensor -> index of the last node that reads it

    emitted: list[tuple[str, np.ndarray, str]] = []
    const_names: dict[tuple[str, str], str] = {}

    def const_c(key: str, arr: np.ndarray, what: str, variant: str = "", role: str = "k") -> str:
        """The C name of a constant (emitted once): <name>_w<i> weights, _b<i> biases, _k<i> others."""
        if (key, variant) not in const_names:
            cname = f"{name}_{role}{sum(1 for c, _, _ in emitted if c.startswith(f'{name}_{role}'))}"
            emitted.append((cname, np.ascontiguousarray(arr, dtype=np.float32), what))
            const_names[(key, variant)] = cname
        return const_names[(key, variant)]

    def take(w: int, avoid: tuple[_Buf, ...] = ()) -> _Buf:
        for b in free:
            if b not in avoid:       # a Gemm never writes over the activation it reads
                free.remove(b)
                b.size = max(b.size, w)
                return b
        b = _Buf(f"b{len(bufs)}", w)
        bufs.append(b)
        return b

    steps: list[_Step] = []
    net = Network(name, n_in, steps, emitted, bufs)
    for i, n in enumerate(model.nodes):
        label = f"{n.op_type} {n.name or n.outputs[0]}"
        if n.op_type == "Constant":
            val = n.attrs.get("value")
            if not isinstance(val, np.ndarray):
                raise UnsupportedModel(f"{path}: Constant {n.name!r} is not a tensor constant")
            consts[n.outputs[0]] = val
            continue
        ins = [resolve(t) for t in n.inputs if t]
        for t in ins:
            if t not in width and t not in consts:
                raise UnsupportedModel(f"{path}: node {label} reads {t!r} before any node makes it")
        dyn = [t for t in ins if t in width]
        if not dyn:
            raise UnsupportedModel(f"{path}: node {label} computes on constants only; fold it first")
        a_t = dyn[0]
        a_w = width[a_t]
        out_t = n.outputs[0]
        if n.op_type == "Identity":
            alias[out_t] = a_t
            last[a_t] = max(last.get(a_t, -1), last.get(out_t, -1))
            continue
        # the inputs read for the last time here leave their buffers (before the output is placed,
        # so that an elementwise node can write over its input)
        for t in set(dyn):
            b = buf_of[t]
            if last.get(t) == i and b.name in live:
                live[b.name].discard(t)
                if not live[b.name]:
                    free.append(b)

        def out_buf(w: int, in_place_ok: bool) -> _Buf:
            if out_t == out_name:
                if w != N_OUT:
                    raise UnsupportedModel(f"{path}: the output has {w} values per state; the C API "
                                           f"writes u[{N_OUT}]")
                return u_buf
            src = buf_of[a_t]
            if in_place_ok and src in free:
                free.remove(src)          # elementwise, over an activation read for the last time
                src.size = max(src.size, w)
                return src
            return take(w, avoid=tuple(buf_of[t] for t in dyn))

        if n.op_type in ("Gemm", "MatMul"):
            if len(dyn) != 1 or ins[0] != a_t:
                raise UnsupportedModel(f"{path}: {label}: the C export takes A as the activation and B "
                                       f"(and C) as constants")
            b = consts[ins[1]]
            if b.dtype != np.float32 or b.ndim != 2:
                raise UnsupportedModel(f"{path}: {label}: B must be a 2-D float32 constant")
            trans_b = n.op_type == "Gemm" and bool(n.attrs.get("transB", 0))
            if n.op_type == "Gemm" and n.attrs.get("transA", 0):
                raise UnsupportedModel(f"{path}: {label}: Gemm with transA = 1 is not supported")
            mat = b.T if trans_b else b                                   # -> (K, N)
            alpha = float(n.attrs.get("alpha", 1.0)) if n.op_type == "Gemm" else 1.0
            beta = float(n.attrs.get("beta", 1.0)) if n.op_type == "Gemm" else 0.0
            k_, n_ = mat.shape
            if k_ != a_w:
                raise UnsupportedModel(f"{path}: {label}: B has {k_} rows for {a_w} inputs")
            # [K][N]: the loops run over the outputs innermost (vectorizable, no chain of dependent
            # adds), each output summed over its inputs in order, as ONNX Runtime sums them
            w_name = const_c(ins[1], mat, f"{ins[1]} ({k_} inputs x {n_} outputs)"
                             + (", transposed to [input][output]" if trans_b else ""), "KN", "w")
            bias = None
            if len(ins) > 2 and beta != 0.0:
                c = _vector(consts[ins[2]], n_, f"{label} C")
                # ONNX Runtime broadcasts beta * C into the output first: one float32 product
                cv = np.full(n_, c, np.float32) if isinstance(c, float) else c
                if beta != 1.0:
                    cv = (np.float32(beta) * cv).astype(np.float32)
                bias = const_c(ins[2], cv, f"{ins[2]} ({n_},)" + (f" times beta {beta:g}" if beta != 1.0 else ""),
                               f"beta{beta}", "b")
            ob = out_buf(n_, False)
            steps.append(_Step("gemm", label, ob, n_, a=buf_of[a_t], k=k_, weight=w_name, bias=bias, alpha=alpha))
            net.macs += k_ * n_
            net.other_flops += n_ if bias else 0
            width[out_t] = n_
        elif n.op_type in ("Add", "Sub", "Mul", "Div"):
            sym = {"Add": "+", "Sub": "-", "Mul": "*", "Div": "/"}[n.op_type]
            if len(ins) != 2:
                raise UnsupportedModel(f"{path}: {label} needs two operands")
            if len(dyn) == 2:
                if width[ins[0]] != width[ins[1]]:
                    raise UnsupportedModel(f"{path}: {label}: operands of {width[ins[0]]} and {width[ins[1]]} values")
                a_buf, b_buf = buf_of[ins[0]], buf_of[ins[1]]
                ob = out_buf(a_w, True)
                steps.append(_Step("binary", label, ob, a_w, a=a_buf, b=b_buf, op=sym))
            else:
                cidx = 1 if ins[0] == a_t else 0
                cval = _vector(consts[ins[cidx]], a_w, f"{label} operand {ins[cidx]!r}")
                if isinstance(cval, float):
                    cref, vec = c_float(cval), False
                else:
                    cref, vec = const_c(ins[cidx], cval, f"{ins[cidx]} ({a_w},)"), True
                a_buf = buf_of[a_t]
                ob = out_buf(a_w, True)
                steps.append(_Step("binary", label, ob, a_w, a=a_buf, op=sym, const=cref,
                                   const_vector=vec, const_first=cidx == 0))
            net.other_flops += a_w
            width[out_t] = a_w
        else:   # unary activations
            op = {"Relu": "relu", "LeakyRelu": "leaky", "Sigmoid": "sigmoid", "Tanh": "tanh"}[n.op_type]
            a_buf = buf_of[a_t]
            ob = out_buf(a_w, True)
            steps.append(_Step("unary", label, ob, a_w, a=a_buf, op=op,
                               leak=float(n.attrs.get("alpha", 0.01)) if op == "leaky" else 0.0))
            net.activations[op] = net.activations.get(op, 0) + a_w
            width[out_t] = a_w
        ob = steps[-1].out
        buf_of[out_t] = ob
        if ob not in (x_buf, u_buf):
            live.setdefault(ob.name, set()).add(out_t)
    final = resolve(out_name)
    if final not in width or final == xin.name:
        raise UnsupportedModel(f"{path}: the output {out_name!r} is not computed by a node of the graph")
    if buf_of[final] is not u_buf:      # the output's node was an Identity's input: copy it out
        if width[final] != N_OUT:
            raise UnsupportedModel(f"{path}: the output has {width[final]} values per state; the C API "
                                   f"writes u[{N_OUT}]")
        steps.append(_Step("unary", f"Identity {out_name}", u_buf, N_OUT, a=buf_of[final], op="copy"))
    return net


# -- C text ---------------------------------------------------------------------------------

def _array_text(cname: str, arr: np.ndarray, what: str) -> str:
    per_line = 8
    dims = "".join(f"[{d}]" for d in arr.shape)
    flat = [c_float(v) for v in arr.reshape(-1)]
    if arr.ndim == 2:
        rows = []
        for r in range(arr.shape[0]):
            vals = flat[r * arr.shape[1]:(r + 1) * arr.shape[1]]
            lines = [", ".join(vals[j:j + per_line]) for j in range(0, len(vals), per_line)]
            rows.append("  {" + ",\n   ".join(lines) + "}")
        body = ",\n".join(rows)
    else:
        body = ",\n".join("  " + ", ".join(flat[j:j + per_line]) for j in range(0, len(flat), per_line))
    return f"/* {what} */\nstatic const float {cname}{dims} = {{\n{body}\n}};\n"


def _logistic_text(fname: str, madd: str, qual: str) -> str:
    # the rational approximation of ONNX Runtime's CPU Sigmoid (MLAS's logistic kernel, whose
    # coefficients are Eigen's): p(z)/q(z) + 1/2 on z clamped to [-18, 18], evaluated in its
    # order (Horner in z^2), so that fused multiply-adds give its bits; the result clamped to
    # [0, 1] (MLAS clamps below; unfused rounding can pass 1 by an ulp, and u > 1 would ask a
    # rotor for more than w_max)
    return f"""{qual} float {fname}(float z)
{{
  const float v = z < -18.0f ? -18.0f : (z > 18.0f ? 18.0f : z);
  const float v2 = v * v;
  float p = {madd}(v2, 4.37031012579801e-11f, 1.15627324459942e-07f);
  float q = {madd}(v2, 6.10247389755681e-13f, 5.76102136993427e-09f);
  float s;
  p = {madd}(v2, p, 6.08574864600143e-05f);
  p = {madd}(v2, p, 8.51377133304701e-03f);
  p = {madd}(v2, p, 2.48287947061529e-01f);
  q = {madd}(v2, q, 6.29106785017040e-06f);
  q = {madd}(v2, q, 1.70198817374094e-03f);
  q = {madd}(v2, q, 1.16817656904453e-01f);
  q = {madd}(v2, q, 9.93151921023180e-01f);
  s = v * p / q + 0.5f;
  return s < 0.0f ? 0.0f : (s > 1.0f ? 1.0f : s);
}}
"""


def forward_text(net: Network, fname: str, madd: str, qual: str = "void", logistic: str | None = None,
                 signature: str | None = None) -> str:
    """The C function computing the network: ``qual fname(x, u)`` with ``madd(a, b, c)`` = a*b + c."""
    sig = signature or f"const float x[{net.n_in}], float u[{N_OUT}]"
    logistic = logistic or f"{net.name}_logistic"
    body: list[str] = []
    if net.bufs:
        body.append(f"  float {', '.join(f'{b.name}[{b.size}]' for b in net.bufs)};"
                    f"  /* activations: {sum(b.size for b in net.bufs) * 4} bytes of stack */")
    k_max = max((s.k for s in net.steps if s.kind == "gemm"), default=0)
    if k_max:
        body.append(f"  int nz[{k_max}];  /* indices of a layer's inputs that are not zero */")
        body.append("  int j, k, i, m;")
    else:
        body.append("  int j;")
    for s in net.steps:
        y, a, n = s.out.name, s.a.name if s.a else "", s.width
        body.append(f"  /* {s.node} */")
        if s.kind == "gemm":
            W, M = s.weight, madd
            # A zero input (a ReLU's, most often) adds exactly nothing: 0 * w = +-0, and these
            # sums start at +0 and never hold -0, so leaving it out changes no bit, and saves
            # about half the work after a ReLU (the header's cost is the worst case, no zero).
            # The others are taken four at a time, in order: each output is still summed over
            # its inputs from the first to the last (ONNX Runtime's order), and it is loaded
            # and stored once per four multiply-adds instead of once per multiply-add.
            body.append("  m = 0;")
            body.append(f"  for (k = 0; k < {s.k}; ++k) if ({a}[k] != 0.0f) nz[m++] = k;")
            body.append(f"  for (j = 0; j < {n}; ++j) {y}[j] = 0.0f;")
            body.append("  for (i = 0; i + 4 <= m; i += 4) {")
            body.append(f"    const float *w0 = {W}[nz[i]], *w1 = {W}[nz[i + 1]], *w2 = {W}[nz[i + 2]], *w3 = {W}[nz[i + 3]];")
            body.append(f"    const float a0 = {a}[nz[i]], a1 = {a}[nz[i + 1]], a2 = {a}[nz[i + 2]], a3 = {a}[nz[i + 3]];")
            body.append(f"    for (j = 0; j < {n}; ++j)")
            body.append(f"      {y}[j] = {M}(a3, w3[j], {M}(a2, w2[j], {M}(a1, w1[j], {M}(a0, w0[j], {y}[j]))));")
            body.append("  }")
            body.append("  for (; i < m; ++i) {")
            body.append(f"    const float *w0 = {W}[nz[i]];")
            body.append(f"    const float a0 = {a}[nz[i]];")
            body.append(f"    for (j = 0; j < {n}; ++j) {y}[j] = {M}(a0, w0[j], {y}[j]);")
            body.append("  }")
            if s.alpha != 1.0 and s.bias:
                body.append(f"  for (j = 0; j < {n}; ++j) {y}[j] = {madd}({y}[j], {c_float(s.alpha)}, {s.bias}[j]);")
            elif s.alpha != 1.0:
                body.append(f"  for (j = 0; j < {n}; ++j) {y}[j] = {c_float(s.alpha)} * {y}[j];")
            elif s.bias:
                body.append(f"  for (j = 0; j < {n}; ++j) {y}[j] = {y}[j] + {s.bias}[j];")
        elif s.kind == "binary":
            if s.b is not None:
                rhs = f"{a}[j] {s.op} {s.b.name}[j]"
            else:
                c = f"{s.const}[j]" if s.const_vector else s.const
                rhs = f"{c} {s.op} {a}[j]" if s.const_first else f"{a}[j] {s.op} {c}"
            body.append(f"  for (j = 0; j < {n}; ++j) {y}[j] = {rhs};")
        else:
            expr = {"relu": f"{a}[j] > 0.0f ? {a}[j] : 0.0f",
                    "leaky": f"{a}[j] >= 0.0f ? {a}[j] : {c_float(s.leak)} * {a}[j]",
                    "sigmoid": f"{logistic}({a}[j])",
                    "tanh": f"tanhf({a}[j])", "copy": f"{a}[j]"}[s.op]
            body.append(f"  for (j = 0; j < {n}; ++j) {y}[j] = {expr};")
    return f"{qual} {fname}({sig})\n{{\n" + "\n".join(body) + "\n}\n"


@dataclass
class CExport:
    """The two files of one model, and what the header states about it."""

    name: str           # C identifier part
    stem: str           # file stem (<stem>.h, <stem>.c)
    header: str
    source: str
    net: Network
    metadata: dict
    onnx_sha256: str

    @property
    def macro(self) -> str:
        return f"GCNET_{self.name.upper()}"

    def write(self, out_dir: str | Path) -> tuple[Path, Path]:
        """Write <stem>.h and <stem>.c into out_dir (made if missing) -> their paths."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        h, c = out / f"{self.stem}.h", out / f"{self.stem}.c"
        for path, text in ((h, self.header), (c, self.source)):
            tmp = path.with_name(f".{path.name}.tmp")
            tmp.write_text(text)
            tmp.replace(path)
        return h, c

    def host_source(self) -> str:
        """One translation unit: the header, the source (its #include replaced by the header)."""
        return self.source.replace(f'#include "{self.stem}.h"\n', self.header)

    def costs(self) -> dict:
        """Operation counts, bytes and estimated times (for the model card), JSON-ready."""
        n = self.net
        est = {}
        for cpu, (hz, lo, hi, why) in CPU_ESTIMATES.items():
            est[cpu] = {"us_low": round(n.macs * lo / hz * 1e6, 1), "us_high": round(n.macs * hi / hz * 1e6, 1),
                        "cycles_per_madd": [lo, hi], "assumes": why}
        return {"multiply_adds": n.macs, "other_flops": n.other_flops, "activations": dict(n.activations),
                "flash_bytes": n.flash_bytes, "stack_bytes": n.ram_bytes, "static_ram_bytes": 0,
                "estimates": est}


def _short(v: str) -> str:
    """A metadata number in 3 significant digits (the text itself if it is not a number)."""
    try:
        return f"{float(v):.3g}"
    except ValueError:
        return v


def _fmt_int(v: int) -> str:
    return f"{v:,}"


def _header(ex_name: str, stem: str, net: Network, meta: dict, sha: str, onnx_file: str) -> str:
    M = f"GCNET_{ex_name.upper()}"
    names = json.loads(meta.get("input_names", "[]")) or [f"x{i}" for i in range(net.n_in)]
    units = json.loads(meta.get("input_units", "[]")) or ["?"] * net.n_in
    mean = json.loads(meta["normalization_mean"]) if "normalization_mean" in meta else None
    std = json.loads(meta["normalization_std"]) if "normalization_std" in meta else None
    lim = json.loads(meta.get("rotor_limits", "{}"))
    w_min, w_max = float(lim.get("w_min", 0.0)), float(lim.get("w_max", 1.0))
    rows = []
    for i, (nm, un) in enumerate(zip(names, units)):
        norm = f"  mean {mean[i]:+.4g}, std {std[i]:.4g}" if mean and std else ""
        rows.append(f" *   x[{i:2d}] {nm:7s} {un:6s} {INPUT_MEANING.get(nm, '')}{';' if norm else ''}{norm}")
    waypoint = meta.get("task") == "waypoint"
    frame = (" *   For this waypoint model x..vz are in the target's frame: rotated about the down\n"
             " *   axis by minus the target yaw (position first made relative to the target).\n") if waypoint else ""
    acts = ", ".join(f"{v} {k}" for k, v in net.activations.items())
    vehicle = meta.get("vehicle", LEGACY_VEHICLE_TEXT)
    if re.fullmatch(r"[a-z][a-z0-9_]*", vehicle):   # a vehicle's name (metadata vehicle, vehicle_hash)
        vehicle = (f"{vehicle} (quad_model config/vehicles/{vehicle}.yaml, content hash "
                   f"{meta.get('vehicle_hash') or 'unknown'})")
    costs = (f" *   {_fmt_int(net.macs)} multiply-adds (the worst case: zero inputs of a layer are skipped),\n"
             f" *   {_fmt_int(net.other_flops)} other adds / elementwise operations, {acts}.\n"
             f" *   Flash: {_fmt_int(net.flash_bytes)} bytes of weights and constants (static const float),\n"
             f" *   plus the code. RAM: no static data; {_fmt_int(net.ram_bytes)} bytes of stack (activations and\n"
             f" *   a layer's list of non-zero inputs) and a few words of locals.")
    return f"""/* {stem}.h: the G&CNet {stem} as dependency-free C99 (its ONNX graph, node by node).
 *
 * Generated by `gcnet-export --c {onnx_file} --out DIR` ({GENERATOR})
 * from {onnx_file}, sha256 {sha}:
 * do not edit, export again.
 *
 * Vehicle: {vehicle}.
 * Scenario {meta.get('scenario', '?')}: task {meta.get('task', '?')}, variant {meta.get('variant', '?')}, test MSE {_short(meta.get('test_mse', '?'))}
 * (its model card: {stem}.md).
 *
 * Input x: the state relative to the target in SPEC order, units and frames, raw (the network
 * normalizes it itself, with the training split's statistics below); for each call, e.g. at
 * 500 Hz as in the paper:
{chr(10).join(rows)}
 *   Relative to the target: position minus the target position, yaw minus the target yaw.
{frame} *
 * Output u[i] in [0, 1] for rotor i + 1 (1 front-left, 2 front-right, 3 back-right, 4 back-left):
 * the speed command w = w_min + (w_max - w_min) u, rotor limits "{lim.get('name', '?')}"
 * {w_min:g}..{w_max:g} rpm ({M.lower()}_rpm returns it; rad/s = rpm * pi / 30).
 *
 * Cost of one call:
{costs}
 * Re-entrant (no state), no allocation, only <math.h>. Build: cc -std=c99 -O2 -c {stem}.c.
 * Multiply-adds are a * b + c, rounded twice (the same bits from every C99 compiler that does
 * not contract); define GCNET_USE_FMA=1 on an FPU with a fused multiply-add (Cortex-M4F/M7,
 * ARMv8, x86-64 with -mfma) to round once as ONNX Runtime's CPU kernels do: its outputs, bit
 * for bit. Either way within 1e-5 of ONNX Runtime on the training box.
 */
#ifndef {M}_H
#define {M}_H

#ifdef __cplusplus
extern "C" {{
#endif

#define {M}_N_IN {net.n_in}            /* inputs, the table above */
#define {M}_N_OUT {N_OUT}             /* outputs u1..u4 */
#define {M}_W_MIN_RPM {c_float(w_min)}    /* rotor speed at u = 0 */
#define {M}_W_MAX_RPM {c_float(w_max)}   /* rotor speed at u = 1 */
#define {M}_MULTIPLY_ADDS {net.macs}
#define {M}_FLASH_BYTES {net.flash_bytes}
#define {M}_STACK_BYTES {net.ram_bytes}
#define {M}_ONNX_SHA256 "{sha}"

/* x (raw state, table above) -> u in [0, 1]^4: the ONNX graph's output */
void {M.lower()}(const float x[{M}_N_IN], float u[{N_OUT}]);

/* x -> rotor speed commands [rpm]: w_min + (w_max - w_min) u */
void {M.lower()}_rpm(const float x[{M}_N_IN], float rpm[{N_OUT}]);

#ifdef __cplusplus
}}
#endif

#endif /* {M}_H */
"""


def _source(ex_name: str, stem: str, net: Network, w_min: float, w_max: float) -> str:
    M = f"GCNET_{ex_name.upper()}"
    fn = M.lower()
    parts = [f"/* {stem}.c: the G&CNet {stem}; generated by {GENERATOR}, see {stem}.h. Do not edit. */\n"
             f'#include "{stem}.h"\n',
             "#include <math.h>\n",
             "#if defined(GCNET_USE_FMA) && GCNET_USE_FMA\n"
             "#define GCNET_MADD(a, b, c) fmaf((a), (b), (c))\n"
             "#else\n"
             "#define GCNET_MADD(a, b, c) ((a) * (b) + (c))\n"
             "#endif\n"]
    parts += [_array_text(cn, arr, what) for cn, arr, what in net.consts]
    if net.uses_logistic:
        parts.append(_logistic_text(f"{net.name}_logistic", "GCNET_MADD", "static"))
    parts.append(forward_text(net, fn, "GCNET_MADD", signature=f"const float x[{M}_N_IN], float u[{N_OUT}]"))
    # the span as numpy's float32 rotor mapping computes it: w_min + (w_max - w_min) * u
    parts.append(f"void {fn}_rpm(const float x[{M}_N_IN], float rpm[{N_OUT}])\n{{\n"
                 f"  float u[{N_OUT}];\n  int i;\n  {fn}(x, u);\n"
                 f"  for (i = 0; i < {N_OUT}; ++i) rpm[i] = {M}_W_MIN_RPM + {c_float(w_max - w_min)} * u[i];\n}}\n")
    return "\n".join(parts)


def export(onnx_path: str | Path, stem: str | None = None) -> CExport:
    """Read a G&CNet ONNX file and write it as C -> CExport (nothing written to disk).

    Refuses (UnsupportedModel, one line) a graph with an operator outside SUPPORTED, and (the
    policy's ModelError) a model without the G&CNet metadata the header documents."""

    path = Path(onnx_path)
    data = path.read_bytes() if path.is_file() else None
    if data is None:
        raise UnsupportedModel(f"no model file at {path}")
    try:
        model = onnx_reader.parse(data)
    except onnx_reader.OnnxReadError as exc:
        raise UnsupportedModel(f"{path}: {exc}") from None
    stem = stem or path.stem
    name = c_name(stem)
    info = check_metadata(str(path), model.metadata, [i.shape for i in model.inputs],
                          [o.shape for o in model.outputs])
    net = lower(model, name, str(path))
    sha = hashlib.sha256(data).hexdigest()
    header = _header(name, stem, net, model.metadata, sha, path.name)
    source = _source(name, stem, net, info.limits.w_min, info.limits.w_max)
    return CExport(name, stem, header, source, net, model.metadata, sha)
