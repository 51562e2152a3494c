"""ONNX export of a trained G&CNet, normalization inside the graph, metadata in the file.

The exported graph maps the raw state (B, n_inputs) in SPEC order and units to u (B, 4) in
[0, 1]. It uses torch's legacy TorchScript exporter (no onnxscript, weights inside the file;
FINDINGS). The metadata keys are those gcnet_controller.policy.REQUIRED_METADATA demands, the
vehicle it was made for (``vehicle``, ``vehicle_hash``: name and content hash of its file), plus
provenance (dataset size, training time, framework versions, normalization statistics).

Run: gcnet-export runs/hover_nominal --out src/gcnet_controller/gcnet_controller/models/hover_nominal.onnx

``gcnet-export --c MODEL.onnx --out DIR`` writes the model as dependency-free C99 instead:
DIR/<stem>.h and DIR/<stem>.c (gcnet_controller.c_export; no torch, onnx or onnxruntime needed).
"""
from __future__ import annotations

import argparse
import io
import json
import os
import sys
import warnings
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from gcnet_controller.policy import FORMAT_VERSION, OUTPUT_NAMES, GcnetPolicy
from quad_model import load_params

from .core_install import training_command
from .scenario_info import scenario_info

if TYPE_CHECKING:
    from .network import GcNet

# torch, onnx and onnxruntime are imported where they are used: `gcnet-export --help` answers
# without them (~4 s)

OPSET = 17
INPUT_NAME = "x"
OUTPUT_NAME = "u"
PARITY_TOL = 1e-5


def build_metadata(rec: dict) -> dict[str, str]:
    """metadata_props (str -> str) of a best.pt record."""
    info = scenario_info(rec["scenario"], rec.get("vehicle"))
    lim = info.limits()
    # the vehicle the datasets were solved for (a record from before it was kept: the default one)
    vehicle = load_params(vehicle=info.vehicle)
    made_for = rec.get("vehicle_hash") or vehicle.content_hash
    if made_for != vehicle.content_hash:
        raise ValueError(f"the vehicle file of {info.vehicle!r} changed since the datasets were solved (hash "
                         f"{made_for}, now {vehicle.content_hash}): solve them again for this file")
    model_state = rec["model"]
    return {
        "gcnet_format": FORMAT_VERSION,
        "input_names": json.dumps(list(info.input_names)),
        "input_units": json.dumps(list(info.input_units)),
        "output_names": json.dumps(list(OUTPUT_NAMES)),
        "output_units": json.dumps(["1"] * 4),
        "output_meaning": "normalized rotor command u in [0,1]; rpm = w_min + (w_max - w_min) u",
        "input_frame": "state relative to the target: NED position, world velocity, ZYX Euler, "
                       "FRD body rates, rotor speeds rpm (1 FL, 2 FR, 3 BR, 4 BL), M_ext FRD",
        # what the network flies: a flight of another vehicle refuses it (gcnet_controller.policy.check_vehicle)
        "vehicle": vehicle.name,
        "vehicle_hash": vehicle.content_hash,
        "variant": info.variant,
        "task": info.task,
        "scenario": info.name,
        "rotor_limits": json.dumps({"name": info.limits_name, "w_min": lim.w_min, "w_max": lim.w_max}),
        "dataset_manifest_sha256": rec["manifest_sha256"],
        "dataset_dir": str(rec.get("data_dir", "")),
        "dataset_shards": json.dumps(rec.get("shard_files", [])),
        "dataset_extra": json.dumps([{k: e[k] for k in ("data_dir", "manifest_sha256", "region", "shard_files")}
                                     for e in rec.get("extra_datasets", [])]),
        "dataset_trajectories_train": str(rec["n_traj_train"]),
        "dataset_trajectories_test": str(rec["n_traj_test"]),
        "dataset_samples_train": str(rec["n_samples_train"]),
        "dataset_samples_test": str(rec["n_samples_test"]),
        "test_mse": repr(float(rec["test_mse"])),
        "test_mse_by_dataset": json.dumps(rec.get("test_mse_by_dataset", {})),
        "best_epoch": str(rec["best_epoch"]),
        "epochs_run": str(rec["epochs_run"]),
        "training_time_s": f"{rec['training_time_s']:.1f}",
        "hidden_layers": json.dumps(rec["hidden"]),
        "normalization_mean": json.dumps([float(v) for v in model_state["in_mean"]]),
        "normalization_std": json.dumps([float(v) for v in model_state["in_std"]]),
        "train_config": json.dumps(rec["config"]),
        "train_command": rec.get("command", ""),
        "framework_versions": json.dumps(rec["versions"]),
    }


def to_onnx_bytes(net: GcNet) -> bytes:
    """Serialized ONNX graph of a GcNet with a dynamic batch axis."""
    import torch

    class Exportable(torch.nn.Module):
        """GcNet.forward as the traced graph (normalization included)."""

        def __init__(self, inner: GcNet):
            super().__init__()
            self.net = inner

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return self.net(x)

    net = net.eval()
    buf = io.BytesIO()
    dummy = torch.zeros(1, net.n_inputs)
    with warnings.catch_warnings():
        # the legacy exporter is chosen on purpose (no onnxscript, weights inside; FINDINGS)
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(Exportable(net), (dummy,), buf, dynamo=False, opset_version=OPSET,
                          input_names=[INPUT_NAME], output_names=[OUTPUT_NAME],
                          dynamic_axes={INPUT_NAME: {0: "batch"}, OUTPUT_NAME: {0: "batch"}})
    return buf.getvalue()


def parity_inputs(net: GcNet, n: int = 10_000, seed: int = 0) -> np.ndarray:
    """(n, n_inputs) float32 random raw states spread over +-3 std of the training statistics."""
    rng = np.random.default_rng(seed)
    mean = net.in_mean.numpy().astype(np.float64)
    std = net.in_std.numpy().astype(np.float64)
    return (mean + std * rng.uniform(-3.0, 3.0, (n, net.n_inputs))).astype(np.float32)


def parity_error(net: GcNet, onnx_path: str | os.PathLike, n: int = 10_000, seed: int = 0) -> float:
    """Max |u_onnxruntime - u_torch| over n random inputs."""
    import onnxruntime as ort
    import torch

    x = parity_inputs(net, n, seed)
    with torch.no_grad():
        u_torch = net(torch.from_numpy(x)).numpy()
    sess = ort.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    u_ort = sess.run(None, {sess.get_inputs()[0].name: x})[0]
    return float(np.max(np.abs(u_ort - u_torch)))


def export_onnx(run: str | os.PathLike, out_path: str | os.PathLike,
                extra_metadata: dict[str, str] | None = None, check_parity: bool = True) -> dict:
    """Export a training folder's best.pt (or a best.pt path) to ``out_path``; return metadata.

    The file is written atomically, then loaded back through GcnetPolicy (so the shipped file is
    proven loadable) and checked against torch on 10,000 random inputs (max error <= 1e-5).
    """
    import onnx

    from .train import load_best

    net, rec = load_best(run)
    model = onnx.load_from_string(to_onnx_bytes(net))
    meta = build_metadata(rec)
    meta.update(extra_metadata or {})
    del model.metadata_props[:]
    for key, value in meta.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, str(value)
    model.doc_string = (f"G&CNet {meta['scenario']}: raw state ({len(json.loads(meta['input_names']))},) "
                        f"in SPEC units -> u in [0,1]^4")
    onnx.checker.check_model(model)
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp")
    onnx.save_model(model, str(tmp))
    try:
        info = scenario_info(rec["scenario"], rec.get("vehicle"))
        GcnetPolicy.load(tmp, expect_variant=info.variant, expect_task=info.task,
                         expect_limits=info.limits(), expect_vehicle=load_params(vehicle=info.vehicle))
        if check_parity:
            err = parity_error(net, tmp)
            if not err <= PARITY_TOL:
                raise RuntimeError(f"ONNX/torch parity error {err:.2e} exceeds {PARITY_TOL:g}")
            meta["parity_max_abs_error"] = f"{err:.2e}"
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            tmp.unlink()
    return meta


def export_c(onnx_path: str | os.PathLike, out_dir: str | os.PathLike) -> tuple[Path, Path, dict]:
    """Write ``out_dir/<stem>.h`` and ``.c`` of an exported model -> (h, c, the C costs).

    Raises gcnet_controller.c_export.UnsupportedModel (an operator it does not write, an
    unreadable file) or gcnet_controller.policy.ModelError (metadata the controller refuses)."""
    from gcnet_controller.c_export import export

    ex = export(onnx_path)
    h, c = ex.write(out_dir)
    return h, c, ex.costs()


@training_command("gcnet-export")
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="gcnet-export", description=__doc__.split("\n")[0])
    ap.add_argument("run", nargs="?", help="training folder (with best.pt) or a best.pt file")
    ap.add_argument("--out", required=True, help="ONNX file to write (with --c: the folder for <stem>.h and <stem>.c)")
    ap.add_argument("--c", metavar="MODEL.onnx", default=None,
                    help="write this exported model as C99 (DIR/<stem>.h, DIR/<stem>.c) instead of exporting a run")
    args = ap.parse_args(argv)
    if args.c is not None:
        if args.run is not None:
            ap.error("give either a training run or --c MODEL.onnx, not both")
        from gcnet_controller.c_export import UnsupportedModel
        from gcnet_controller.policy import ModelError

        try:
            h, c, costs = export_c(args.c, args.out)
        except (UnsupportedModel, ModelError) as exc:
            print(f"gcnet-export: error: {exc}", file=sys.stderr)
            return 2
        print(f"wrote {h} and {c}: {costs['multiply_adds']:,} multiply-adds, {costs['flash_bytes']:,} bytes "
              f"of weights, {costs['stack_bytes']:,} bytes of stack")
        return 0
    if args.run is None:
        ap.error("a training run (or --c MODEL.onnx) is required")
    meta = export_onnx(args.run, args.out)
    print(f"wrote {args.out}: {meta['scenario']}, test MSE {float(meta['test_mse']):.3e}, "
          f"parity {meta.get('parity_max_abs_error')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
