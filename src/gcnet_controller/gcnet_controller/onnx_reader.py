"""An ONNX file read without the ``onnx`` package: the graph, its weights and its metadata.

The node's C backend must work in the core install, which has onnxruntime but not ``onnx`` (a
training extra), and onnxruntime does not hand out a model's initializers. An ONNX file is one
protocol-buffers message (``ModelProto``); the few messages and fields a G&CNet graph uses are
read here straight from the wire format (varints, length-delimited fields, fixed32/64), with the
field numbers of onnx/onnx.proto. Unknown fields are skipped, as protobuf readers do.
``tests/unit/test_c_export.py`` holds the result to what ``onnx.load`` gives for every shipped model.

Only what the C exporter needs is kept: nodes (op, inputs, outputs, attributes), float32
initializers (``Constant`` nodes' tensors too), the graph's inputs and outputs with their shapes,
opset imports and ``metadata_props``.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

# TensorProto.DataType values this reader turns into arrays (the rest are refused by name)
FLOAT, INT64, DOUBLE = 1, 7, 11
_DTYPE_NAMES = {0: "UNDEFINED", 1: "FLOAT", 2: "UINT8", 3: "INT8", 4: "UINT16", 5: "INT16", 6: "INT32",
                7: "INT64", 8: "STRING", 9: "BOOL", 10: "FLOAT16", 11: "DOUBLE", 12: "UINT32",
                13: "UINT64", 16: "BFLOAT16"}
_NUMPY = {FLOAT: np.dtype("<f4"), INT64: np.dtype("<i8"), DOUBLE: np.dtype("<f8")}


class OnnxReadError(ValueError):
    """The bytes are not an ONNX model this reader can take (the message says where)."""


@dataclass
class Node:
    """One NodeProto: ``attrs`` maps a name to a float, int, bytes, ndarray or list of those."""

    op_type: str
    inputs: list[str]
    outputs: list[str]
    name: str = ""
    domain: str = ""
    attrs: dict = field(default_factory=dict)


@dataclass
class ValueInfo:
    """A graph input or output: name, element type, shape (int for a fixed dim, str for a named one)."""

    name: str
    elem_type: int
    shape: tuple


@dataclass
class OnnxModel:
    """What the C exporter reads of a ModelProto."""

    ir_version: int
    opsets: dict[str, int]             # domain ('' = ai.onnx) -> version
    metadata: dict[str, str]
    nodes: list[Node]
    initializers: dict[str, np.ndarray]
    inputs: list[ValueInfo]            # graph inputs that are not initializers
    outputs: list[ValueInfo]


def _varint(buf: bytes, pos: int) -> tuple[int, int]:
    result = shift = 0
    while True:
        if pos >= len(buf):
            raise OnnxReadError("truncated varint")
        b = buf[pos]
        pos += 1
        result |= (b & 0x7F) << shift
        if not b & 0x80:
            return result, pos
        shift += 7
        if shift > 70:
            raise OnnxReadError("varint longer than 10 bytes")


def _signed(v: int) -> int:
    """An int64 field's varint (two's complement in 64 bits) as a Python int."""
    return v - (1 << 64) if v >= 1 << 63 else v


def _fields(buf: bytes):
    """Yield (field number, wire type, value) of one message: an int for varints, bytes for
    length-delimited fields, the raw 4 or 8 bytes for fixed32 / fixed64."""
    pos, n = 0, len(buf)
    while pos < n:
        key, pos = _varint(buf, pos)
        num, wt = key >> 3, key & 7
        if wt == 0:
            v, pos = _varint(buf, pos)
        elif wt == 2:
            ln, pos = _varint(buf, pos)
            if pos + ln > n:
                raise OnnxReadError(f"field {num} runs past the end of its message")
            v, pos = buf[pos:pos + ln], pos + ln
        elif wt == 5:
            v, pos = buf[pos:pos + 4], pos + 4
        elif wt == 1:
            v, pos = buf[pos:pos + 8], pos + 8
        else:
            raise OnnxReadError(f"wire type {wt} of field {num} is not one protobuf 3 writes")
        yield num, wt, v


def _packed_varints(wt: int, v) -> list[int]:
    """A repeated integer field: packed (one length-delimited run) or one element per field."""
    if wt == 0:
        return [v]
    out, pos = [], 0
    while pos < len(v):
        x, pos = _varint(v, pos)
        out.append(x)
    return out


def _tensor(buf: bytes) -> tuple[str, np.ndarray]:
    """TensorProto -> (name, array); float_data / int64_data / double_data or raw_data."""
    name, dims, dtype, raw = "", [], FLOAT, None
    floats: list[bytes] = []
    ints: list[int] = []
    doubles: list[bytes] = []
    for num, wt, v in _fields(buf):
        if num == 1:
            dims += [_signed(d) for d in _packed_varints(wt, v)]
        elif num == 2:
            dtype = v
        elif num == 4:    # float_data: packed bytes of little-endian floats, or single fixed32s
            floats.append(v)
        elif num == 7:
            ints += [_signed(d) for d in _packed_varints(wt, v)]
        elif num == 8:
            name = v.decode()
        elif num == 9:
            raw = v
        elif num == 10:
            doubles.append(v)
        elif num == 14 and v == 1:
            raise OnnxReadError("tensor keeps its data in an external file (data_location EXTERNAL); "
                                "save the model with its weights inside")
    if dtype not in _NUMPY:
        raise OnnxReadError(f"tensor {name!r} has element type {_DTYPE_NAMES.get(dtype, dtype)}; "
                            "this reader takes FLOAT, DOUBLE and INT64 tensors")
    dt = _NUMPY[dtype]
    if raw is not None:
        arr = np.frombuffer(raw, dtype=dt)
    elif dtype == FLOAT:
        arr = np.frombuffer(b"".join(floats), dtype=dt)
    elif dtype == DOUBLE:
        arr = np.frombuffer(b"".join(doubles), dtype=dt)
    else:
        arr = np.array(ints, dtype=dt)
    count = int(np.prod(dims)) if dims else 1
    if arr.size != count:
        raise OnnxReadError(f"tensor {name!r}: {arr.size} values for dims {dims}")
    return name, arr.reshape(dims).astype(dt.newbyteorder("="), copy=True)


def _attribute(buf: bytes) -> tuple[str, object]:
    """AttributeProto -> (name, value): f, i, s, t, floats or ints (graphs are refused later by op)."""
    name, value = "", None
    floats: list[float] = []
    ints: list[int] = []
    kind = 0
    for num, wt, v in _fields(buf):
        if num == 1:
            name = v.decode()
        elif num == 2:
            value = struct.unpack("<f", v)[0]
        elif num == 3:
            value = _signed(v)
        elif num == 4:
            value = v
        elif num == 5:
            value = _tensor(v)[1]
        elif num == 7:
            floats += (list(struct.unpack(f"<{len(v) // 4}f", v)) if wt == 2 else [struct.unpack("<f", v)[0]])
        elif num == 8:
            ints += [_signed(d) for d in _packed_varints(wt, v)]
        elif num == 20:
            kind = v
    # AttributeProto.type: FLOAT 1, INT 2, FLOATS 6, INTS 7 (proto2 writes a set 0, but be lenient)
    if kind == 6 or (kind == 0 and value is None and floats):
        value = floats
    elif kind == 7 or (kind == 0 and value is None and ints):
        value = ints
    elif value is None and kind in (1, 2):
        value = 0.0 if kind == 1 else 0
    return name, value


def _node(buf: bytes) -> Node:
    n = Node("", [], [])
    for num, _wt, v in _fields(buf):
        if num == 1:
            n.inputs.append(v.decode())
        elif num == 2:
            n.outputs.append(v.decode())
        elif num == 3:
            n.name = v.decode()
        elif num == 4:
            n.op_type = v.decode()
        elif num == 5:
            k, a = _attribute(v)
            n.attrs[k] = a
        elif num == 7:
            n.domain = v.decode()
    return n


def _value_info(buf: bytes) -> ValueInfo:
    name, elem, shape = "", 0, []
    for num, _wt, v in _fields(buf):
        if num == 1:
            name = v.decode()
        elif num == 2:                                    # TypeProto
            for tn, _w, tv in _fields(v):
                if tn != 1:                               # tensor_type only
                    continue
                for sn, _w2, sv in _fields(tv):
                    if sn == 1:
                        elem = sv
                    elif sn == 2:                         # TensorShapeProto
                        for dn, _w3, dv in _fields(sv):
                            if dn != 1:
                                continue
                            dim: int | str = "?"
                            for fn, _w4, fv in _fields(dv):
                                dim = _signed(fv) if fn == 1 else fv.decode() if fn == 2 else dim
                            shape.append(dim)
    return ValueInfo(name, elem, tuple(shape))


def parse(data: bytes) -> OnnxModel:
    """A serialized ModelProto -> OnnxModel; OnnxReadError says what is not readable."""
    ir, opsets, meta, graph = 0, {}, {}, None
    for num, _wt, v in _fields(data):
        if num == 1:
            ir = v
        elif num == 7:
            graph = v
        elif num == 8:
            dom, ver = "", 0
            for fn, _w, fv in _fields(v):
                dom = fv.decode() if fn == 1 else dom
                ver = fv if fn == 2 else ver
            opsets[dom] = ver
        elif num == 14:
            key = val = ""
            for fn, _w, fv in _fields(v):
                key = fv.decode() if fn == 1 else key
                val = fv.decode() if fn == 2 else val
            meta[key] = val
    if graph is None:
        raise OnnxReadError("no graph in the file (not an ONNX model?)")
    nodes, inits, ins, outs = [], {}, [], []
    for num, _wt, v in _fields(graph):
        if num == 1:
            nodes.append(_node(v))
        elif num == 5:
            k, arr = _tensor(v)
            inits[k] = arr
        elif num == 11:
            ins.append(_value_info(v))
        elif num == 12:
            outs.append(_value_info(v))
        elif num == 15:
            raise OnnxReadError("sparse initializers are not supported")
    # IR < 4 lists initializers among the inputs too: those are weights, not inputs
    ins = [i for i in ins if i.name not in inits]
    return OnnxModel(ir, opsets, meta, nodes, inits, ins, outs)


def read(path: str | Path) -> OnnxModel:
    """Read an .onnx file; OnnxReadError (prefixed with the path) when it cannot be read."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise OnnxReadError(f"{path}: cannot read it: {exc.strerror or exc}") from None
    try:
        return parse(data)
    except OnnxReadError as exc:
        raise OnnxReadError(f"{path}: {exc}") from None
    except (UnicodeDecodeError, struct.error, ValueError) as exc:
        raise OnnxReadError(f"{path}: not a readable ONNX model ({exc})") from None
