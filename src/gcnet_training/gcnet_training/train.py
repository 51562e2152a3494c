"""Supervised training of a G&CNet on an optimal-trajectory dataset (SPEC section 3).

Inputs are the states of the optimal trajectories (the target sits at the origin of the
problem frame, so a state IS the network input), targets their optimal commands u in [0, 1]^4.
MSE loss, mini-batch 256, Adam from lr 1e-3 with ReduceLROnPlateau on the test MSE, early
stopping on the test split (the paper's protocol; the evaluation uses closed-loop flights on
held-out initial states, not this number alone). Normalization statistics come from the
training split only.

An output folder holds:
  checkpoint.pt   everything to resume (model, optimizer, scheduler, history, best weights),
                  written atomically after every epoch
  best.pt         the best weights by test MSE with what export needs (statistics, scenario,
                  dataset hash, test MSE, training time)
  history.json, loss_curve.png, result.json
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import platform
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import torch
from torch import nn

from .network import HIDDEN, GcNet
from .scenario_info import ScenarioInfo, manifest_vehicle, scenario_info
from .train_config import (BEST, CHECKPOINT, CHECKPOINT_VERSION, HISTORY, LOSS_CURVE, RESULT,  # noqa: F401
                           TrainConfig)


@dataclass
class TrainingData:
    """Arrays of one dataset snapshot. X: (M, nx) SPEC units; U: (M, 4) in [0, 1]."""

    scenario: ScenarioInfo
    manifest_sha256: str
    x_train: np.ndarray
    u_train: np.ndarray
    x_test: np.ndarray
    u_test: np.ndarray
    n_traj_train: int
    n_traj_test: int
    n_traj_manifest: int
    data_dir: str = ""
    shard_files: tuple[str, ...] = ()   # the manifest's shards in this snapshot (later ones are unseen)
    # further datasets of the same scenario appended to both splits (e.g. its 'near' region):
    # dicts of data_dir, manifest_sha256, region, shard_files, n_traj_train, n_traj_test
    extra: tuple[dict, ...] = ()
    n_samples_test_primary: int | None = None   # the primary's share of x_test (None: all)
    vehicle_hash: str = ""   # the content hash of the vehicle file the datasets were solved with ("": unknown)

    def fingerprint(self) -> dict:
        """What a resumed training must find unchanged."""
        fp = {"manifest_sha256": self.manifest_sha256, "n_train": int(len(self.x_train)),
              "n_test": int(len(self.x_test)), "scenario": self.scenario.name}
        if self.extra:
            fp["extra_manifest_sha256"] = [e["manifest_sha256"] for e in self.extra]
        return fp


@dataclass
class TrainResult:
    """Outcome of train(): best test MSE, its epoch, why it stopped, total training time [s]."""

    best_test_mse: float
    best_epoch: int
    epochs_run: int
    stop_reason: str
    training_time_s: float
    out_dir: str
    history: list = field(repr=False, default_factory=list)


def sha256_file(path: str | os.PathLike) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def manifest_and_hash(data_dir: str | os.PathLike) -> tuple[dict, str]:
    """(manifest dict, sha256 of its bytes) of a dataset folder."""
    path = Path(data_dir) / "manifest.json"
    if not path.is_file():
        raise FileNotFoundError(f"no dataset manifest at {path}")
    raw = path.read_bytes()
    return json.loads(raw), hashlib.sha256(raw).hexdigest()


def _subsample_trajectories(x, u, traj, n_keep: int, seed: int):
    ids = np.unique(traj)
    if n_keep >= len(ids):
        return x, u, len(ids)
    keep = np.random.default_rng(seed).choice(ids, size=n_keep, replace=False)
    mask = np.isin(traj, keep)
    return x[mask], u[mask], n_keep


def _load_one(data_dir: Path) -> tuple[dict, str, tuple[np.ndarray, ...]]:
    """(manifest, its sha256, (x_tr, u_tr, traj_tr, x_te, u_te, traj_te)) of one dataset folder."""
    from .dataset import load_samples  # the dataset engineer's reader (contract)

    for _attempt in range(5):
        manifest, sha = manifest_and_hash(data_dir)
        # verify: a shard whose bytes are not the ones the manifest hashed is refused (one line
        # naming the file and both hashes), never trained on; every shard is read for the train
        # split (filtered after reading), so checking here covers the test split's files too
        x_tr, u_tr, t_tr = load_samples(data_dir, split="train", only_success=True, verify=True)
        x_te, u_te, t_te = load_samples(data_dir, split="test", only_success=True)
        _, sha_after = manifest_and_hash(data_dir)
        if sha_after == sha:
            return manifest, sha, (x_tr, u_tr, t_tr, x_te, u_te, t_te)
    raise RuntimeError(f"{data_dir}/manifest.json kept changing while it was read; retry later")


def load_training_data(data_dirs: str | os.PathLike | Sequence[str | os.PathLike],
                       max_train_trajectories: int | None = None, seed: int = 0,
                       repeat: Sequence[int] | None = None) -> TrainingData:
    """Read the train and test splits of one or more dataset folders (manifest.json + shards).

    The first folder is the primary dataset (the scenario's full sampling box, what a model is
    evaluated on); further folders of the same scenario (e.g. its 'near' region) are appended
    to both splits. ``max_train_trajectories`` subsamples the primary's training split only.
    ``repeat`` (one integer >= 1 per folder, default all 1) repeats a folder's training samples
    in every epoch: small sets of hard states (on-policy failures) otherwise weigh as little in
    the loss as their share of the samples, while the closed-loop result hinges on them. The
    test splits are never repeated.

    A dataset may be growing while it is read (a generator appending shards): each manifest is
    hashed before and after loading and the load is repeated until both agree, so the recorded
    hashes name exactly the data that was used.
    """
    dirs = [Path(data_dirs)] if isinstance(data_dirs, (str, os.PathLike)) else [Path(d) for d in data_dirs]
    if not dirs:
        raise ValueError("no dataset folder given")
    if len(set(map(str, dirs))) != len(dirs):
        raise ValueError(f"a dataset folder is given twice: {[str(d) for d in dirs]}")
    repeat = [1] * len(dirs) if repeat is None else [int(r) for r in repeat]
    if len(repeat) != len(dirs) or min(repeat) < 1:
        raise ValueError(f"repeat needs one integer >= 1 per dataset folder ({len(dirs)}), got {repeat}")
    parts, extra, info, target, vehicle = [], [], None, None, None
    for k, data_dir in enumerate(dirs):
        manifest, sha, arrays = _load_one(data_dir)
        name = manifest.get("scenario")
        if name is None:
            raise ValueError(f"{data_dir}/manifest.json has no 'scenario' key")
        this_vehicle = manifest_vehicle(manifest)
        if vehicle is None:
            vehicle = this_vehicle
        elif this_vehicle[0] != vehicle[0] or (this_vehicle[1] and vehicle[1] and this_vehicle[1] != vehicle[1]):
            raise ValueError(f"{data_dir} holds trajectories of vehicle {this_vehicle[0]!r}, the first dataset of "
                             f"{vehicle[0]!r}: a network is trained for one vehicle")
        if info is None:
            info, target = scenario_info(name, vehicle[0]), manifest.get("target")
        elif name != info.name:
            raise ValueError(f"{data_dir} holds scenario {name!r}, the first dataset {info.name!r}: "
                             f"a network is trained on one scenario")
        elif manifest.get("target") != target:
            raise ValueError(f"{data_dir} was solved for the target {manifest.get('target')}, the first "
                             f"dataset for {target}: a network is trained on one problem")
        x_tr, u_tr, t_tr, x_te, u_te, t_te = arrays
        for label, x, u in (("train", x_tr, u_tr), ("test", x_te, u_te)):
            if len(x) == 0:
                raise ValueError(f"{data_dir}: the {label} split has no samples (too few trajectories?)")
            if x.shape[1] != info.n_inputs or u.shape[1] != 4:
                raise ValueError(f"{data_dir}: {label} samples have shapes {x.shape}, {u.shape}; scenario "
                                 f"{name!r} needs (M, {info.n_inputs}) and (M, 4)")
            if not (np.all(np.isfinite(x)) and np.all(np.isfinite(u))):
                raise ValueError(f"{data_dir}: the {label} split holds non-finite samples")
        n_tr = len(np.unique(t_tr))
        if k == 0 and max_train_trajectories is not None:
            x_tr, u_tr, n_tr = _subsample_trajectories(x_tr, u_tr, t_tr, max_train_trajectories, seed)
        n_te = len(np.unique(t_te))
        desc = {"data_dir": str(data_dir), "manifest_sha256": sha,
                "region": manifest.get("region", "full"),
                "shard_files": sorted(str(s["file"]) for s in manifest.get("shards", [])),
                "n_traj_manifest": int(sum(int(s.get("count", 0)) for s in manifest.get("shards", []))),
                "n_traj_train": n_tr, "n_traj_test": n_te, "n_samples_test": int(len(x_te))}
        if repeat[k] > 1:
            desc["repeat"] = repeat[k]
            x_tr, u_tr = np.tile(x_tr, (repeat[k], 1)), np.tile(u_tr, (repeat[k], 1))
        parts.append((x_tr, u_tr, x_te, u_te))
        if k:
            extra.append(desc)
        else:
            primary = desc
    cat = [np.concatenate([p[i] for p in parts]) for i in range(4)]
    return TrainingData(info, primary["manifest_sha256"], *cat,
                        primary["n_traj_train"] + sum(e["n_traj_train"] for e in extra),
                        primary["n_traj_test"] + sum(e["n_traj_test"] for e in extra),
                        primary["n_traj_manifest"], primary["data_dir"], tuple(primary["shard_files"]),
                        tuple(extra), primary["n_samples_test"], vehicle[1])


def _atomic_torch_save(obj, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


def _atomic_write_text(text: str, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def framework_versions() -> dict:
    """Versions that made a model (they travel into its metadata)."""
    import onnx
    import onnxruntime

    return {"python": platform.python_version(), "torch": torch.__version__,
            "numpy": np.__version__, "onnx": onnx.__version__,
            "onnxruntime": onnxruntime.__version__}


def _mse(model: GcNet, z: torch.Tensor, u: torch.Tensor, chunk: int) -> float:
    model.eval()
    total = 0.0
    with torch.no_grad():
        for i in range(0, len(z), chunk):
            d = model.forward_normalized(z[i:i + chunk]) - u[i:i + chunk]
            total += float(torch.sum(d * d))
    model.train()
    return total / (len(z) * u.shape[1])


def plot_loss_curve(history: list[dict], path: Path, title: str) -> None:
    """Train and test MSE (log scale) and the learning rate against the epoch."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [h["epoch"] for h in history]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.semilogy(ep, [h["train_mse"] for h in history], label="train MSE")
    ax.semilogy(ep, [h["test_mse"] for h in history], label="test MSE")
    ax.axhline(3e-4, color="gray", ls="--", lw=0.8, label="paper 3e-4")
    ax.set_xlabel("epoch")
    ax.set_ylabel("MSE of u")
    ax.grid(True, which="both", alpha=0.3)
    ax2 = ax.twinx()
    ax2.semilogy(ep, [h["lr"] for h in history], color="k", alpha=0.3, lw=0.8, label="lr")
    ax2.set_ylabel("learning rate")
    ax.legend(loc="upper right")
    ax.set_title(title)
    fig.tight_layout()
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)


def train(data: TrainingData, out_dir: str | os.PathLike, config: TrainConfig | None = None,
          fresh: bool = False, log: Callable[[str], None] = print) -> TrainResult:
    """Train (or resume) a G&CNet on ``data``; write checkpoints and results into ``out_dir``.

    Resuming requires the same dataset snapshot (manifest hash and sample counts) and the same
    seed and batch size; ``fresh=True`` discards an existing checkpoint instead.
    """
    config = config or TrainConfig()
    config.validate()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)

    model = GcNet(data.scenario.n_inputs)
    if config.init_from is not None:
        init, rec = load_best(config.init_from)
        if rec["scenario"] != data.scenario.name:
            raise ValueError(f"--init-from {config.init_from} is a {rec['scenario']} model, the data "
                             f"are {data.scenario.name}")
        # its normalization came from its own training split, a subset of this one's sources
        model.load_state_dict(init.state_dict())
        log(f"initialized from {config.init_from} (test MSE {rec['test_mse']:.3e} on its data)")
    else:
        model.set_normalization(data.x_train.mean(axis=0), data.x_train.std(axis=0))
    # fused: one kernel for all parameters, ~10 % faster per batch on this CPU
    opt = torch.optim.Adam(model.parameters(), lr=config.lr, fused=True)
    sched = torch.optim.lr_scheduler.ReduceLROnPlateau(opt, mode="min", factor=config.lr_factor,
                                                       patience=config.lr_patience,
                                                       min_lr=config.min_lr)
    state = {"epoch": 0, "history": [], "best_test_mse": math.inf, "best_epoch": 0,
             "bad_epochs": 0, "elapsed_s": 0.0, "best_model": None}
    ckpt_path = out / CHECKPOINT
    if ckpt_path.exists() and not fresh:
        ckpt = torch.load(ckpt_path, map_location="cpu", weights_only=False)
        if ckpt.get("version") != CHECKPOINT_VERSION:
            raise ValueError(f"{ckpt_path}: checkpoint version {ckpt.get('version')} is not "
                             f"{CHECKPOINT_VERSION}; start over with --fresh")
        if ckpt["data"] != data.fingerprint():
            raise ValueError(f"{ckpt_path} was trained on another dataset snapshot "
                             f"({ckpt['data']}) than {data.fingerprint()}: resume is only for "
                             f"the same data; use --fresh or another --out")
        for key in ("seed", "batch_size", "max_train_trajectories"):
            if ckpt["config"][key] != getattr(config, key):
                raise ValueError(f"{ckpt_path}: {key} was {ckpt['config'][key]}, now "
                                 f"{getattr(config, key)}; resume needs the same value or --fresh")
        model.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["optimizer"])
        sched.load_state_dict(ckpt["scheduler"])
        state = ckpt["state"]
        log(f"resumed from {ckpt_path} at epoch {state['epoch']} "
            f"(best test MSE {state['best_test_mse']:.3e} at epoch {state['best_epoch']})")

    # normalize once: the statistics are fixed, so the epochs run on ready float32 tensors
    mean_t, std_t = model.in_mean.double().numpy(), model.in_std.double().numpy()
    z_tr = torch.from_numpy(((data.x_train - mean_t) / std_t).astype(np.float32))
    u_tr = torch.from_numpy(data.u_train.astype(np.float32))
    z_te = torch.from_numpy(((data.x_test - mean_t) / std_t).astype(np.float32))
    u_te = torch.from_numpy(data.u_test.astype(np.float32))
    n = len(z_tr)
    log(f"{data.scenario.name}: {data.n_traj_train} train / {data.n_traj_test} test trajectories, "
        f"{n} / {len(z_te)} samples, {data.scenario.n_inputs} inputs, threads {config.threads}")
    loss_fn = nn.MSELoss()
    stop_reason = ""
    t_session = time.monotonic()
    elapsed0 = state["elapsed_s"]
    while True:
        if state["epoch"] >= config.epochs:
            stop_reason = f"reached {config.epochs} epochs"
            break
        if state["bad_epochs"] >= config.early_stop_patience:
            stop_reason = f"early stop: no better test MSE for {config.early_stop_patience} epochs"
            break
        if config.max_minutes is not None and state["elapsed_s"] >= 60.0 * config.max_minutes:
            stop_reason = f"time budget of {config.max_minutes} min spent"
            break
        epoch = state["epoch"] + 1
        t0 = time.monotonic()
        # the permutation depends only on (seed, epoch), so an interrupted run resumes identically
        gen = torch.Generator().manual_seed(config.seed * 1_000_003 + epoch)
        perm = torch.randperm(n, generator=gen)
        running, batches = 0.0, 0
        partial = False
        budget_end = (None if config.max_minutes is None
                      else t_session + 60.0 * config.max_minutes - elapsed0)
        model.train()
        for i in range(0, n, config.batch_size):
            # on a crowded machine one epoch can take minutes: the budget is checked per batch
            if budget_end is not None and batches % 64 == 0 and batches and time.monotonic() > budget_end:
                partial = True
                break
            idx = perm[i:i + config.batch_size]
            loss = loss_fn(model.forward_normalized(z_tr[idx]), u_tr[idx])
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            running += float(loss.detach())
            batches += 1
        train_mse = running / batches
        test_mse = _mse(model, z_te, u_te, config.eval_batch)
        sched.step(test_mse)
        lr = opt.param_groups[0]["lr"]
        state["epoch"] = epoch
        state["elapsed_s"] = elapsed0 + (time.monotonic() - t_session)
        state["history"].append({"epoch": epoch, "train_mse": train_mse, "test_mse": test_mse,
                                 "lr": lr, "epoch_s": time.monotonic() - t0,
                                 "elapsed_s": state["elapsed_s"],
                                 "fraction": batches * config.batch_size / n if partial else 1.0})
        improved = test_mse < state["best_test_mse"]
        if improved:
            state["best_test_mse"] = test_mse
            state["best_epoch"] = epoch
            state["bad_epochs"] = 0
            state["best_model"] = {k: v.clone() for k, v in model.state_dict().items()}
        else:
            state["bad_epochs"] += 1
        log(f"epoch {epoch:4d}  train {train_mse:.3e}  test {test_mse:.3e}{' *' if improved else '  '}"
            f"  lr {lr:.1e}  {time.monotonic() - t0:5.1f} s  total {state['elapsed_s'] / 60:5.1f} min")
        _atomic_torch_save({"version": CHECKPOINT_VERSION, "model": model.state_dict(),
                            "optimizer": opt.state_dict(), "scheduler": sched.state_dict(),
                            "state": state, "config": asdict(config),
                            "data": data.fingerprint()}, ckpt_path)
        if improved:
            _save_best(out, data, config, state)
        if partial:
            stop_reason = f"time budget of {config.max_minutes} min spent (last epoch partial)"
            break
        if lr <= config.min_lr * 1.0001 and state["bad_epochs"] >= config.lr_patience:
            stop_reason = f"learning rate at its floor {config.min_lr:g} and no progress"
            break
    if state["best_model"] is None:
        raise RuntimeError("training ran no epoch")
    state["test_mse_by_dataset"] = _test_mse_by_dataset(model, state["best_model"], data, z_te, u_te,
                                                        config.eval_batch)
    _save_best(out, data, config, state)
    history = state["history"]
    _atomic_write_text(json.dumps(history, indent=1), out / HISTORY)
    plot_loss_curve(history, out / LOSS_CURVE,
                    f"{data.scenario.name}: {data.n_traj_train} train trajectories")
    result = TrainResult(state["best_test_mse"], state["best_epoch"], state["epoch"], stop_reason,
                         state["elapsed_s"], str(out), history)
    summary = {k: v for k, v in asdict(result).items() if k != "history"}
    summary.update(test_mse_by_dataset=state["test_mse_by_dataset"])
    summary.update(data=data.fingerprint(), n_traj_train=data.n_traj_train,
                   n_traj_test=data.n_traj_test, config=asdict(config))
    _atomic_write_text(json.dumps(summary, indent=1), out / RESULT)
    log(f"done ({stop_reason}): best test MSE {result.best_test_mse:.3e} at epoch "
        f"{result.best_epoch}, {result.training_time_s / 60:.1f} min")
    return result


def _test_mse_by_dataset(model: GcNet, best: dict, data: TrainingData, z_te: torch.Tensor,
                         u_te: torch.Tensor, chunk: int) -> dict[str, float]:
    """Test MSE of the best weights on each dataset's test split ({data_dir: mse}), the primary
    (full box: the paper's test set) first; the recorded test MSE is that of their union.
    Leaves the best weights in ``model`` (training is over)."""
    model.load_state_dict(best)
    n0 = data.n_samples_test_primary if data.n_samples_test_primary is not None else len(data.x_test)
    sizes = [n0] + [int(e["n_samples_test"]) for e in data.extra]
    names = [data.data_dir] + [e["data_dir"] for e in data.extra]
    result, start = {}, 0
    for name, n in zip(names, sizes):
        if n:
            result[name] = _mse(model, z_te[start:start + n], u_te[start:start + n], chunk)
        start += n
    return result


def _save_best(out: Path, data: TrainingData, config: TrainConfig, state: dict) -> None:
    s = data.scenario
    _atomic_torch_save({
        "version": CHECKPOINT_VERSION,
        "model": state["best_model"],
        "n_inputs": s.n_inputs,
        "hidden": list(HIDDEN),
        "scenario": s.name,
        "variant": s.variant,
        "task": s.task,
        "limits_name": s.limits_name,
        "vehicle": s.vehicle,                # the datasets' vehicle: the export writes it into the model
        "vehicle_hash": data.vehicle_hash,
        "manifest_sha256": data.manifest_sha256,
        "data_dir": data.data_dir,
        "shard_files": list(data.shard_files),
        "extra_datasets": [dict(e) for e in data.extra],
        "n_traj_train": data.n_traj_train,
        "n_traj_test": data.n_traj_test,
        "n_samples_train": int(len(data.x_train)),
        "n_samples_test": int(len(data.x_test)),
        "test_mse": state["best_test_mse"],
        "test_mse_by_dataset": state.get("test_mse_by_dataset", {}),
        "best_epoch": state["best_epoch"],
        "epochs_run": state["epoch"],
        "training_time_s": state["elapsed_s"],
        "config": asdict(config),
        "versions": framework_versions(),
        "command": " ".join([Path(sys.argv[0]).name] + sys.argv[1:]),
    }, out / BEST)


def load_best(out_dir_or_file: str | os.PathLike) -> tuple[GcNet, dict]:
    """(model in eval mode, its best.pt record) from a training folder or a best.pt path."""
    path = Path(out_dir_or_file)
    if path.is_dir():
        path = path / BEST
    rec = torch.load(path, map_location="cpu", weights_only=False)
    model = GcNet(rec["n_inputs"], tuple(rec["hidden"]))
    model.load_state_dict(rec["model"])
    model.eval()
    return model, rec
