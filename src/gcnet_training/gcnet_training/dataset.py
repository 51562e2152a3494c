"""Datasets of energy-optimal trajectories: resumable, sharded generation and loading.

Layout (the contract between the OCP and the training engineer)::

    <out>/manifest.json            scenario, box, seed, N, solver options, code version, shards, split
    <out>/shards/shard_NNNNN.npz   traj_id (n,), x0 (n, nx), t (n, 2N+1), x (n, 2N+1, nx),
                                   u (n, 2N+1, 4), T (n,), energy (n,), success (n,), status (n,)

A shard is the unit of work: its initial states are a reflected random walk through the
sampling box drawn from (seed, shard index) alone, and it is solved serially with warm starts
from the previous step, so a shard's content depends only on (seed, shard index, N, solver
options). A killed run therefore loses at most the shards in flight, and the same command
regenerates exactly those. Shards and the manifest are written atomically (temporary file,
then rename); the manifest is rewritten after every finished shard, so readers may use a
dataset while it grows.

Every shard's sha256 is in the manifest: training reads with ``verify=True`` and refuses a shard
whose bytes changed (bit rot, a bad copy) in one line naming the file and both hashes; the same
``generate`` command re-makes such a shard (and a missing one) on resume.
"""
from __future__ import annotations

import concurrent.futures as cf
import datetime as _dt
import hashlib
import json
import multiprocessing as mp
import os
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterable

import numpy as np


from .ocp_settings import DEFAULT_N
from .scenarios import OcpScenario, OcpScenarioError, load_ocp_scenario

if TYPE_CHECKING:  # CasADi: imported where a solve needs it, so readers work in the core install
    from .ocp import EnergyOptimalOCP, OCPSolution

FORMAT_VERSION = 1
MANIFEST_NAME = "manifest.json"
SHARD_DIR = "shards"
INITIAL_STATES_NAME = "initial_states.npy"   # given initial states (on-policy datasets)
DEFAULT_SHARD_SIZE = 500
DEFAULT_WALK_STEP = 0.03
TEST_FRACTION_DENOM = 10  # one trajectory in each block of 10 ids is a test trajectory


class DatasetError(ValueError):
    """A dataset request or directory is invalid (the message says what and where)."""


# ------------------------------------------------------------------------ sampling
def walk_states(scenario: OcpScenario, seed: int, shard_index: int, count: int,
                step: float = DEFAULT_WALK_STEP) -> np.ndarray:
    """(count, nx) initial states: reflected Gaussian random walk in the box, from (seed, shard).

    The walk lives in the unit cube (step = standard deviation per coordinate, in box widths)
    and starts uniformly; reflection keeps the uniform distribution stationary, so every step
    is uniform on the box while consecutive states are neighbours (good warm starts).
    """
    rng = np.random.default_rng([int(seed), int(shard_index)])
    a = np.empty((count, scenario.nx))
    cur = rng.random(scenario.nx)
    for i in range(count):
        a[i] = cur
        cur = cur + step * rng.standard_normal(scenario.nx)
        cur = np.abs(cur)           # reflect at 0
        cur = 1.0 - np.abs(1.0 - cur)  # reflect at 1
        cur = np.clip(cur, 0.0, 1.0)   # a step > 1 box width could still overshoot
    return scenario.box_low + (scenario.box_high - scenario.box_low) * a


# ------------------------------------------------------------------------ split
def _splitmix64(v: np.ndarray) -> np.ndarray:
    z = (v + np.uint64(0x9E3779B97F4A7C15)).astype(np.uint64)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


def is_test(traj_id, manifest: dict) -> np.ndarray:
    """Bool array: which trajectory ids are in the test split (exactly 1 in each block of 10 ids).

    Deterministic from the manifest's split seed alone, independent of the dataset's size.
    """
    ids = np.asarray(traj_id, dtype=np.int64)
    if np.any(ids < 0):
        raise DatasetError("trajectory ids must be non-negative")
    split = manifest.get("split", {})
    seed = np.uint64(int(split.get("seed", manifest.get("seed", 0))) & 0xFFFFFFFFFFFFFFFF)
    with np.errstate(over="ignore"):
        block = (ids // TEST_FRACTION_DENOM).astype(np.uint64)
        chosen = _splitmix64(block ^ _splitmix64(np.asarray([seed], dtype=np.uint64))) % np.uint64(TEST_FRACTION_DENOM)
    return (ids % TEST_FRACTION_DENOM).astype(np.uint64) == chosen


# ------------------------------------------------------------------------ worker side
@dataclass(frozen=True)
class ShardTask:
    """Everything a worker needs to make one shard (picklable, self-contained)."""

    scenario: OcpScenario
    N: int
    seed: int
    shard_index: int
    first_id: int
    count: int
    walk_step: float
    x0: np.ndarray | None = None   # (count, nx) given initial states; None: the shard's random walk
    warm: bool = True              # warm-start each solve from the shard's last success (False: cold)


_local = threading.local()  # one OCP per (scenario, N) per worker thread (CasADi solvers are not shared)
_progress_queue = None
_parent_pid = None


def _worker_init(queue, parent_pid) -> None:
    global _progress_queue, _parent_pid
    _progress_queue, _parent_pid = queue, parent_pid


def _ocp_for(scenario: OcpScenario, N: int) -> EnergyOptimalOCP:
    from .ocp import EnergyOptimalOCP

    cache = getattr(_local, "ocps", None)
    if cache is None:
        cache = _local.ocps = {}
    key = (scenario.name, scenario.target, scenario.target_psi, scenario.target_min_vx, scenario.limits,
           scenario.adaptive, scenario.max_tilt, scenario.box_low.tobytes(), scenario.box_high.tobytes(), N,
           scenario.params.name, scenario.params.content_hash)
    if key not in cache:
        cache[key] = EnergyOptimalOCP(scenario, N)
    return cache[key]


def solve_shard(task: ShardTask) -> dict[str, Any]:
    """Solve every trajectory of one shard serially with warm starts; return its arrays and stats."""
    ocp = _ocp_for(task.scenario, task.N)
    X0 = task.x0 if task.x0 is not None else walk_states(task.scenario, task.seed, task.shard_index,
                                                           task.count, task.walk_step)
    K = 2 * task.N + 1
    nx = task.scenario.nx
    out = {"traj_id": np.arange(task.first_id, task.first_id + task.count, dtype=np.int64),
           "x0": X0, "t": np.zeros((task.count, K)), "x": np.zeros((task.count, K, nx)),
           "u": np.zeros((task.count, K, 4)), "T": np.zeros(task.count), "energy": np.zeros(task.count),
           "success": np.zeros(task.count, dtype=bool)}
    status: list[str] = []
    prev: OCPSolution | None = None
    t_start = time.perf_counter()
    solve_time, iters, warm_ok = 0.0, 0, 0
    for i, x0 in enumerate(X0):
        if _parent_pid is not None and os.getppid() != _parent_pid:
            os._exit(3)  # the generating process died: stop instead of solving for nobody
        sol = ocp.solve(x0, warm_from=prev if task.warm else None)
        out["t"][i], out["x"][i], out["u"][i] = sol.t, sol.x, sol.u
        out["T"][i], out["energy"][i], out["success"][i] = sol.T, sol.energy, sol.success
        status.append(sol.status if sol.success or sol.status != "Solve_Succeeded" else "Constraint_Violation")
        solve_time += sol.solve_time
        iters += sol.iterations
        warm_ok += int(sol.warm and sol.success)
        if sol.success:
            prev = sol
        if _progress_queue is not None:
            _progress_queue.put(1)
    out["status"] = np.array(status, dtype="U32")
    stats = {"wall_s": time.perf_counter() - t_start, "solve_s": solve_time, "iterations": iters,
             "warm_success": warm_ok}
    return {"index": task.shard_index, "arrays": out, "stats": stats}


# ------------------------------------------------------------------------ files
def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _atomic_write_bytes(path: Path, write: Callable[[Any], None]) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    with open(tmp, "wb") as f:
        write(f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def shard_name(index: int) -> str:
    return f"{SHARD_DIR}/shard_{index:05d}.npz"


def write_shard(out: Path, index: int, arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    """Write one shard atomically; return its manifest entry."""
    rel = shard_name(index)
    path = out / rel
    path.parent.mkdir(parents=True, exist_ok=True)
    _atomic_write_bytes(path, lambda f: np.savez(f, **arrays))
    return _shard_entry(index, rel, path, arrays)


def _shard_entry(index: int, rel: str, path: Path, arrays) -> dict[str, Any]:
    ids = arrays["traj_id"]
    return {"index": int(index), "file": rel, "sha256": _sha256(path), "count": int(len(ids)),
            "n_success": int(np.sum(arrays["success"])), "first_id": int(ids[0]) if len(ids) else None}


def write_manifest(out: Path, manifest: dict) -> None:
    manifest = dict(manifest)
    manifest["shards"] = sorted(manifest["shards"], key=lambda s: s["index"])
    manifest["n_done"] = int(sum(s["count"] for s in manifest["shards"]))
    manifest["n_success"] = int(sum(s["n_success"] for s in manifest["shards"]))
    manifest["complete"] = manifest["n_done"] == manifest["count"]
    manifest["updated"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    data = (json.dumps(manifest, indent=1) + "\n").encode()
    _atomic_write_bytes(out / MANIFEST_NAME, lambda f: f.write(data))


def read_manifest(path: str | os.PathLike) -> dict:
    """The manifest of a dataset directory (or of the manifest file itself)."""
    path = Path(path)
    file = path / MANIFEST_NAME if path.is_dir() else path
    try:
        return json.loads(file.read_text())
    except FileNotFoundError:
        raise DatasetError(f"no dataset manifest at {file}") from None
    except json.JSONDecodeError as exc:
        raise DatasetError(f"{file}: malformed manifest: {exc}") from None


def code_version() -> str:
    """Git commit of the source tree, '-dirty' when gcnet_training or quad_model has uncommitted
    changes (other packages do not change the trajectories); 'unknown' outside a git checkout."""
    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=10)
        if head.returncode != 0:
            return "unknown"
        top = subprocess.run(["git", "rev-parse", "--show-toplevel"], cwd=here, capture_output=True, text=True,
                             timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--", "src/gcnet_training", "src/quad_model"],
                               cwd=top or here, capture_output=True, text=True, timeout=10).stdout.strip()
        return head.stdout.strip() + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


# ------------------------------------------------------------------------ generation
# manifest keys that must agree for a rerun to continue a dataset rather than mix two
_IDENTITY_KEYS = ("format_version", "scenario", "nx", "box", "rotor_limits", "target", "seed", "N",
                  "count", "shard_size", "walk", "solver")


def _check_int(name: str, value, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise DatasetError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


def model_parameters(params) -> dict[str, float]:
    """The vehicle's scalar parameters, its name and content hash (the model the trajectories were
    computed with)."""
    from dataclasses import fields

    return {f.name: getattr(params, f.name) for f in fields(params) if f.name != "rotor_limits"}


def plan_manifest(scenario: OcpScenario, count: int, seed: int, N: int, shard_size: int,
                  walk_step: float, given: dict | None = None) -> dict[str, Any]:
    """The identity part of a dataset's manifest (what defines its content).

    ``given``: description of explicit initial states (replaces the random walk).
    """
    from .ocp import EnergyOptimalOCP

    ocp_options = EnergyOptimalOCP.describe_options(scenario, N)
    walk = ({"kind": "reflected_gaussian", "step": float(walk_step), "start": "uniform",
             "rng": "numpy default_rng([seed, shard_index])"} if given is None else given)
    return {
        "format_version": FORMAT_VERSION, "scenario": scenario.name, "region": scenario.region,
        "nx": scenario.nx, "state_names": list(scenario.state_names), "box": scenario.box_dict(),
        "rotor_limits": {"name": scenario.limits_name, "w_min": scenario.limits.w_min,
                         "w_max": scenario.limits.w_max},
        "target": scenario.target_dict(), "seed": int(seed), "N": int(N),
        "count": int(count), "shard_size": int(shard_size),
        "walk": walk,
        "solver": ocp_options,
        "model": model_parameters(scenario.params),   # its name and content_hash: the vehicle
        "split": {"rule": "test iff traj_id % 10 == splitmix64(traj_id // 10 ^ splitmix64(seed)) % 10",
                  "seed": int(seed), "test_fraction": 1.0 / TEST_FRACTION_DENOM},
        "arrays": {"t": "(n, 2N+1) s, node0, mid0, node1, ..., nodeN", "x": "(n, 2N+1, nx) state (rpm, N m)",
                   "u": "(n, 2N+1, 4) commands in [0, 1]", "x0": "(n, nx)", "T": "(n,) s",
                   "energy": "(n,) integral of ||u||^2 dt [s]", "success": "(n,) bool",
                   "status": "(n,) IPOPT return status", "traj_id": "(n,) int64"},
    }


def _existing_shards(out: Path, manifest: dict, old: dict | None, tasks: dict[int, ShardTask]) -> list[dict]:
    """Shards already finished: those of the old manifest whose file is intact, plus any shard
    renamed into place but not yet recorded (a kill between the two writes)."""
    kept: dict[int, dict] = {}
    for entry in (old or {}).get("shards", []):
        path = out / entry["file"]
        if entry["index"] in tasks and path.is_file():
            actual = _sha256(path)
            if actual == entry["sha256"]:
                kept[entry["index"]] = entry
            else:  # changed after it was recorded: regenerate rather than trust it
                print(f"gcnet-dataset: {path}: sha256 {actual} differs from the manifest's {entry['sha256']}; "
                      "re-making the shard", file=sys.stderr)
                path.unlink()
    for index, task in tasks.items():
        if index in kept:
            continue
        path = out / shard_name(index)
        if not path.is_file():
            continue
        try:
            with np.load(path) as z:
                arrays = {k: z[k] for k in ("traj_id", "success")}
                ok = np.array_equal(arrays["traj_id"], np.arange(task.first_id, task.first_id + task.count))
                ok = ok and z["x"].shape == (task.count, 2 * task.N + 1, task.scenario.nx)
        except Exception:  # a damaged file is regenerated, never trusted
            ok = False
        if ok:
            kept[index] = _shard_entry(index, shard_name(index), path, arrays)
        else:
            path.unlink()
    return list(kept.values())


def generate(scenario: str | OcpScenario, count: int, out: str | os.PathLike, workers: int = 2, seed: int = 0,
             N: int = DEFAULT_N, shard_size: int = DEFAULT_SHARD_SIZE, walk_step: float = DEFAULT_WALK_STEP,
             scheduler: str | None = None, progress: bool = True,
             initial_states: np.ndarray | None = None, source: dict | None = None) -> dict:
    """Generate (or continue) a dataset of ``count`` trajectories in ``out``; return the manifest.

    ``workers`` local processes by default; with ``scheduler`` ("tcp://host:port" or a
    distributed.Client) the shards are computed on that Dask cluster and written here.
    ``initial_states`` (count, nx): solve from these states (in order, so neighbours warm-start
    each other) instead of random walks; they are stored in ``<out>/initial_states.npy`` and
    identified in the manifest by their sha256 and ``source`` (how they were made).
    """
    from . import ocp  # noqa: F401  CasADi before anything is created (core install: one line, no folder)

    if isinstance(scenario, str):
        scenario = load_ocp_scenario(scenario)
    given = None
    if initial_states is not None:
        initial_states = np.ascontiguousarray(initial_states, dtype=np.float64)
        if initial_states.ndim != 2 or initial_states.shape[1] != scenario.nx:
            raise DatasetError(f"initial_states must have shape (count, {scenario.nx}) for {scenario.name}, "
                               f"got {initial_states.shape}")
        if not np.all(np.isfinite(initial_states)):
            raise DatasetError("initial_states hold non-finite values")
        if count != len(initial_states):
            raise DatasetError(f"count {count} differs from the {len(initial_states)} given initial states")
        given = {"kind": "given", "file": INITIAL_STATES_NAME,
                 "sha256": hashlib.sha256(initial_states.tobytes()).hexdigest(), "source": source or {}}
    count = _check_int("count", count, 1)
    workers = _check_int("workers", workers, 1)
    shard_size = _check_int("shard_size", shard_size, 1)
    N = _check_int("N", N, 2)
    seed = _check_int("seed", seed, 0)
    if not (isinstance(walk_step, (int, float)) and 0.0 < walk_step <= 1.0):
        raise DatasetError(f"walk_step must be in (0, 1] box widths, got {walk_step!r}")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise DatasetError(f"output {out} exists and is not a directory")
    (out / SHARD_DIR).mkdir(parents=True, exist_ok=True)
    for tmp in (out / SHARD_DIR).glob(".*.tmp*"):
        tmp.unlink()
    for tmp in out.glob(".*.tmp*"):
        tmp.unlink()

    manifest = plan_manifest(scenario, count, seed, N, shard_size, walk_step, given)
    old = None
    if (out / MANIFEST_NAME).is_file():
        old = read_manifest(out)
        # JSON round trip so tuples and floats compare as they are stored
        planned = json.loads(json.dumps(manifest))
        # the vehicle first (a manifest from before the vehicle's name and hash were recorded counts as this one)
        was, now = old.get("model") or {}, planned["model"]
        if any(was.get(k, now[k]) != now[k] for k in ("name", "content_hash")):
            raise DatasetError(f"{out} holds trajectories of vehicle {was.get('name')!r} (file hash "
                               f"{was.get('content_hash')!r}), this run asks for {now['name']!r} ({now['content_hash']!r}); "
                               "use another --out")
        for key in _IDENTITY_KEYS:
            if old.get(key) != planned.get(key):
                raise DatasetError(f"{out} holds a different dataset: manifest key {key!r} is {old.get(key)!r}, "
                                   f"this run asks for {planned.get(key)!r}; use another --out or the same settings")
    manifest["code_version"] = code_version()
    manifest["created"] = (old or {}).get("created") or _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    if old and old.get("code_version") not in (None, manifest["code_version"]):
        manifest["code_versions_resumed_from"] = sorted(set(old.get("code_versions_resumed_from", []))
                                                        | {old["code_version"]})

    if initial_states is not None:
        _atomic_write_bytes(out / INITIAL_STATES_NAME, lambda f: np.save(f, initial_states))
    tasks = {}
    for i, first in enumerate(range(0, count, shard_size)):
        n = min(shard_size, count - first)
        tasks[i] = ShardTask(scenario, N, seed, i, first, n, walk_step,
                             None if initial_states is None else initial_states[first:first + n])
    manifest["shards"] = _existing_shards(out, manifest, old, tasks)
    manifest["timing"] = (old or {}).get("timing", {"solve_s": 0.0, "shard_wall_s": 0.0, "iterations": 0,
                                                    "warm_success": 0})
    write_manifest(out, manifest)
    pending = [tasks[i] for i in sorted(set(tasks) - {s["index"] for s in manifest["shards"]})]
    if not pending:
        return read_manifest(out)

    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=count, initial=sum(s["count"] for s in manifest["shards"]), unit="traj",
                   desc=scenario.name, smoothing=0.05, dynamic_ncols=True,
                   # into a log file: a line every 30 s rather than one per trajectory
                   mininterval=0.1 if sys.stderr.isatty() else 30.0)

    def finished(result: dict) -> None:
        entry = write_shard(out, result["index"], result["arrays"])
        entry.update({k: round(v, 3) if isinstance(v, float) else v for k, v in result["stats"].items()})
        manifest["shards"].append(entry)
        t = manifest["timing"]
        t["solve_s"] = round(t["solve_s"] + result["stats"]["solve_s"], 3)
        t["shard_wall_s"] = round(t["shard_wall_s"] + result["stats"]["wall_s"], 3)
        t["iterations"] += result["stats"]["iterations"]
        t["warm_success"] += result["stats"]["warm_success"]
        write_manifest(out, manifest)

    try:
        if scheduler is not None:
            _run_dask(scheduler, pending, finished, bar)
        else:
            _run_local(workers, pending, finished, bar)
    finally:
        if bar is not None:
            bar.close()
    return read_manifest(out)


def _run_local(workers: int, pending: list[ShardTask], finished, bar) -> None:
    # one BLAS/OpenMP thread per worker: the workers are the parallelism
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    # fork: no __main__ guard needed in callers; the parent holds no CasADi solver to copy
    ctx = mp.get_context("fork")
    queue = ctx.Queue()
    pool = cf.ProcessPoolExecutor(max_workers=min(workers, len(pending)), mp_context=ctx,
                                  initializer=_worker_init, initargs=(queue, os.getpid()))
    try:
        futures = {pool.submit(solve_shard, t) for t in pending}
        while futures:
            done, futures = cf.wait(futures, timeout=0.5, return_when=cf.FIRST_COMPLETED)
            n = 0
            while not queue.empty():
                try:
                    n += queue.get_nowait()
                except Exception:
                    break
            if bar is not None and n:
                bar.update(n)
            for fut in done:
                finished(fut.result())
    except BaseException:
        # stop the shards in flight now (they are redone on the next run) instead of waiting minutes
        pool.shutdown(wait=False, cancel_futures=True)
        for child in mp.active_children():
            child.terminate()
        raise
    pool.shutdown(wait=True)


def _run_dask(scheduler, pending: list[ShardTask], finished, bar) -> None:
    from distributed import Client, as_completed

    client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
    try:
        futures = [client.submit(solve_shard, t, pure=False, key=f"shard-{t.scenario.name}-{t.seed}-{t.shard_index}")
                   for t in pending]
        for fut in as_completed(futures):
            result = fut.result()
            finished(result)
            if bar is not None:
                bar.update(len(result["arrays"]["traj_id"]))
            fut.release()
    finally:
        if client is not scheduler:
            client.close()


# ------------------------------------------------------------------------ reading
def verify_shard(path: str | os.PathLike, entry: dict) -> None:
    """Raise DatasetError (one line: the file, both hashes, the remedy) unless the shard file of
    manifest ``entry`` in dataset ``path`` exists with the sha256 the manifest recorded."""
    file = Path(path) / entry["file"]
    if not file.is_file():
        raise DatasetError(f"shard {file} listed in {Path(path) / MANIFEST_NAME} is missing; rerun the same "
                           "gcnet-dataset generate command to re-make it")
    actual = _sha256(file)
    if actual != entry["sha256"]:
        raise DatasetError(f"shard {file}: sha256 {actual} does not match the manifest's {entry['sha256']}; "
                           "rerun the same gcnet-dataset generate command to re-make it")


def iter_shards(path: str | os.PathLike, verify: bool = False) -> Iterable[tuple[dict, dict[str, np.ndarray]]]:
    """(manifest entry, arrays) for every shard the manifest lists, in index order.

    verify: check each shard's sha256 against the manifest first (DatasetError on a mismatch)."""
    path = Path(path)
    manifest = read_manifest(path)
    for entry in sorted(manifest.get("shards", []), key=lambda s: s["index"]):
        file = path / entry["file"]
        if verify:
            verify_shard(path, entry)
        with np.load(file) as z:
            yield entry, {k: z[k] for k in z.files}


def load_trajectories(path: str | os.PathLike, split: str = "all", only_success: bool = True,
                      verify: bool = False) -> dict[str, np.ndarray]:
    """All per-trajectory arrays of the selected trajectories, concatenated over shards."""
    if split not in ("train", "test", "all"):
        raise DatasetError(f"split must be 'train', 'test' or 'all', got {split!r}")
    manifest = read_manifest(path)
    parts: dict[str, list[np.ndarray]] = {}
    for _, arrays in iter_shards(path, verify):
        keep = np.ones(len(arrays["traj_id"]), dtype=bool)
        if only_success:
            keep &= arrays["success"]
        if split != "all":
            test = is_test(arrays["traj_id"], manifest)
            keep &= test if split == "test" else ~test
        for k, v in arrays.items():
            parts.setdefault(k, []).append(v[keep])
    if not parts:
        raise DatasetError(f"dataset {path} has no finished shards yet")
    return {k: np.concatenate(v) for k, v in parts.items()}


def load_samples(path: str | os.PathLike, split: str = "train", only_success: bool = True,
                 verify: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flattened node and midpoint samples of the selected trajectories.

    Returns X (M, nx) float64 states, U (M, 4) commands, traj (M,) int64 trajectory ids, with
    M = (number of selected trajectories) * (2N+1). Failed solves never appear (only_success).
    verify: refuse a shard whose sha256 is not the manifest's (DatasetError, one line).
    """
    tr = load_trajectories(path, split, only_success, verify)
    n, K, nx = tr["x"].shape
    return (tr["x"].reshape(n * K, nx).astype(np.float64), tr["u"].reshape(n * K, 4).astype(np.float64),
            np.repeat(tr["traj_id"].astype(np.int64), K))


__all__ = ["DatasetError", "OcpScenarioError", "ShardTask", "generate", "is_test", "iter_shards",
           "load_samples", "load_trajectories", "plan_manifest", "read_manifest", "solve_shard", "verify_shard",
           "walk_states"]
