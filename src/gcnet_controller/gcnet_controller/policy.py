"""The runtime G&CNet policy: an ONNX model with its metadata, evaluated by onnxruntime or by
the model's graph exported to C (``backend='c'``, see c_export and c_backend).

Pure (onnxruntime + numpy, and a C compiler for the C backend; no torch, no rclpy). The model takes the raw state relative to the
target in SPEC order and units (p [m], v [m/s], Euler [rad], body rates [rad/s], rotor speeds
[rpm], and for adaptive models M_ext [N m]) and returns u in [0, 1]^4; its normalization is
inside the graph. A model is refused unless its metadata says what it is (the keys of
REQUIRED_METADATA) and that matches what the caller expects.
"""
from __future__ import annotations

import functools
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import onnxruntime as ort

from quad_model import RotorLimits, VehicleParams

# what a model's metadata must say, and its checks (shared with the C export): metadata.py
from .metadata import (FORMAT_VERSION, LEGACY_VEHICLE, OUTPUT_NAMES, REQUIRED_METADATA, TASKS, VARIANTS,  # noqa: F401
                       ModelError, ModelInfo, check_metadata, check_vehicle, expected_inputs, model_vehicle)

BACKENDS = ("auto", "c", "onnx")


def c_compiler_available() -> bool:
    """True when the C backend could build its library here (a C compiler on PATH or in $CC)."""
    import shutil

    cc = os.environ.get("CC")
    return bool((cc and shutil.which(cc)) or shutil.which("cc") or shutil.which("gcc"))


@dataclass
class GcnetPolicy:
    """A loaded, validated G&CNet. Call it on (n_inputs,) or (B, n_inputs) states.

    ``backend``: 'onnx' (onnxruntime) or 'c' (the graph exported to C by ``c_export``, compiled
    into a cached library and checked against onnxruntime on probe states at load);
    ``backend_note`` says which, and why where ``auto`` fell back to onnxruntime."""

    path: str
    session: ort.InferenceSession
    n_inputs: int
    variant: str
    task: str
    limits: RotorLimits
    input_names: tuple[str, ...]
    metadata: dict
    _input: str = ""
    _output: str = ""
    _one: np.ndarray | None = None   # (1, n_inputs) float32 input buffer of ``one``
    _out: np.ndarray | None = None   # (1, 4) float32 output buffer of ``one``
    _io: object = None               # their onnxruntime IOBinding
    backend: str = "onnx"
    backend_note: str = "onnxruntime"
    _c: object = None                # c_backend.CNetwork of the 'c' backend

    @classmethod
    def load(cls, path: str | os.PathLike, expect_variant: str | None = None,
             expect_task: str | None = None, expect_limits: RotorLimits | None = None,
             expect_n_inputs: int | None = None, backend: str = "onnx",
             expect_vehicle: VehicleParams | None = None) -> "GcnetPolicy":
        """Open an ONNX model and check it; ModelError names the first mismatch or missing key
        (``expect_vehicle``: the vehicle flown, whose model this must be).

        ``backend``: 'onnx', 'c', or 'auto' ('c' where a C compiler exists, else 'onnx'; a C
        build or check that fails falls back to 'onnx' and ``backend_note`` says why). The
        metadata checks are the same for every backend, and made before it is chosen."""
        path = str(path)
        if backend not in BACKENDS:
            raise ModelError(f"backend {backend!r} is not one of {list(BACKENDS)}")
        if not Path(path).is_file():
            raise ModelError(f"no model file at {path}")
        opts = ort.SessionOptions()
        # a controller node shares a few cores with the plant and estimators: one thread
        opts.intra_op_num_threads = 1
        opts.inter_op_num_threads = 1
        try:
            session = ort.InferenceSession(path, sess_options=opts,
                                           providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types
            raise ModelError(f"{path}: onnxruntime cannot load it: {exc}") from None
        meta = dict(session.get_modelmeta().custom_metadata_map)
        inputs, outputs = session.get_inputs(), session.get_outputs()
        info = check_metadata(path, meta, [i.shape for i in inputs], [o.shape for o in outputs],
                              expect_variant, expect_task, expect_limits, expect_n_inputs, expect_vehicle)
        pol = cls(path, session, info.n_inputs, info.variant, info.task, info.limits,
                  info.input_names, meta, inputs[0].name, outputs[0].name)
        if backend == "auto" and not c_compiler_available():
            pol.backend_note = "onnxruntime (auto: no C compiler on PATH)"
        elif backend in ("c", "auto"):
            from .c_backend import CBackendError, CNetwork

            try:
                pol._c = CNetwork.for_policy(pol)
                pol.backend, pol.backend_note = "c", pol._c.describe()
            except CBackendError as exc:
                if backend == "c":
                    raise ModelError(f"{path}: backend c: {exc}") from None
                pol.backend_note = f"onnxruntime (auto: the C backend failed: {exc})"
        return pol

    @property
    def vehicle(self) -> tuple[str, str]:
        """(name, content hash or "" for unknown) of the vehicle the model was made for."""
        return model_vehicle(self.path, self.metadata)

    @property
    def adaptive(self) -> bool:
        return self.variant == "adaptive"

    @property
    def test_mse(self) -> float:
        return float(self.metadata["test_mse"])

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """(n_inputs,) or (B, n_inputs) raw states -> (4,) or (B, 4) commands in [0, 1].

        A non-finite input raises ValueError: a controller must never turn garbage into a command.
        """
        a = np.asarray(x, dtype=np.float64)
        single = a.ndim == 1
        if single:
            a = a[None, :]
        if a.ndim != 2 or a.shape[1] != self.n_inputs:
            raise ValueError(f"policy input must have shape ({self.n_inputs},) or "
                             f"(B, {self.n_inputs}), got {np.shape(x)}")
        with np.errstate(over="ignore"):
            # a value beyond float32 range becomes inf here and is refused with the rest
            a = a.astype(np.float32)
        finite = np.isfinite(a)
        if not finite.all():
            rows, cols = np.nonzero(~finite)
            bad = sorted({self.input_names[c] for c in cols})
            raise ValueError(f"non-finite policy input in {bad} (rows {sorted(set(rows.tolist()))[:10]})")
        if self._c is not None:
            u = self._c.batch(a)
        else:
            u = self.session.run([self._output], {self._input: a})[0]
        if not np.all(np.isfinite(u)):
            raise ValueError(f"{self.path}: model produced a non-finite command")
        return u[0] if single else u

    def one(self, x: np.ndarray) -> np.ndarray:
        """(n_inputs,) raw state -> (4,) command in [0, 1]: ``__call__`` for one vehicle, the
        controller node's per-tick path, ~20 us cheaper: its input and output buffers stay bound
        to the session (onnxruntime's IOBinding, no tensors made per call), and the checks are
        on sums (a sum is finite only when every term is). The command returned is that output
        buffer: read it before the next call. The 'c' backend makes the same checks in C
        (``c_backend.CNetwork.one``): ~2 us a call here, against ~11 us for onnxruntime."""
        c = self._c
        if c is not None:
            u = c.one(x)
            if u is None:        # an entry beyond float32's range, or NaN: named the slow way
                return self(x)
            return u
        io = self._io
        if io is None:
            io = self._bind()
        # every entry inside float32's range (3.4e38; min and max carry a NaN through): the cast
        # below can neither overflow nor warn; anything else goes the slow way and is named
        if not (-3e38 < float(x.min()) and float(x.max()) < 3e38):
            return self(x)
        self._one[0] = x
        self.session.run_with_iobinding(io)
        u = self._out[0]
        if not math.isfinite(float(u.sum())):
            raise ValueError(f"{self.path}: model produced a non-finite command")
        return u

    def _bind(self):
        self._one = np.zeros((1, self.n_inputs), dtype=np.float32)
        self._out = np.zeros((1, 4), dtype=np.float32)
        io = self.session.io_binding()
        # OrtValues over the numpy buffers (CPU: the same memory, no copy either way)
        io.bind_ortvalue_input(self._input, ort.OrtValue.ortvalue_from_numpy(self._one))
        io.bind_ortvalue_output(self._output, ort.OrtValue.ortvalue_from_numpy(self._out))
        self._io = io
        return io


@functools.lru_cache(maxsize=64)
def model_is_adaptive(model: str) -> bool:
    """Whether a model (shipped name or .onnx path) takes the moment estimate (its metadata's
    variant): what decides the controller node's subscriptions (``GcnetNode.streams``)."""
    from .models import model_path

    return GcnetPolicy.load(model_path(model)).adaptive
