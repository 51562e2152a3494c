"""Dataset generation: determinism, resumability after a kill, Dask, split, failures, errors."""
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from gcnet_training import ocp as ocp_module
from gcnet_training.dataset import (DatasetError, generate, is_test, iter_shards, load_samples,
                                    load_trajectories, read_manifest, walk_states)
from gcnet_training.dataset_cli import main as cli_main
from gcnet_training.scenarios import OcpScenarioError, load_ocp_scenario

N_TEST = 20
REF = dict(scenario="hover_adaptive", N=N_TEST, shard_size=2, seed=7)
REF_COUNT = 16


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted run (one worker process) that the other runs are compared with."""
    out = tmp_path_factory.mktemp("ref") / "ds"
    generate(count=REF_COUNT, out=out, workers=1, progress=False, **REF)
    return out


def _shards(path):
    return {e["index"]: a for e, a in iter_shards(path, verify=True)}


def _assert_same_trajectories(a, b):
    sa, sb = _shards(a), _shards(b)
    assert sorted(sa) == sorted(sb)
    for i in sa:
        for key in ("traj_id", "x0", "t", "x", "u", "T", "energy", "success", "status"):
            np.testing.assert_array_equal(sa[i][key], sb[i][key], err_msg=f"shard {i} {key}")


def test_walk_is_deterministic_in_the_box_and_covers_it():
    sc = load_ocp_scenario("waypoint_adaptive")
    a = walk_states(sc, 3, 5, 3000)
    np.testing.assert_array_equal(a, walk_states(sc, 3, 5, 3000))
    assert not np.array_equal(a[:10], walk_states(sc, 3, 6, 10))
    assert np.all(a >= sc.box_low) and np.all(a <= sc.box_high)
    unit = (a - sc.box_low) / (sc.box_high - sc.box_low)
    # consecutive states are neighbours (warm starts) ...
    assert np.median(np.abs(np.diff(unit, axis=0))) < 0.05
    # ... while every step is uniform on the box (uniform start, reflection keeps it stationary):
    # pooled over many shards' walks, each quarter of every coordinate holds a quarter of the states
    pooled = np.concatenate([walk_states(sc, 3, s, 10) for s in range(2000)])
    unit = (pooled - sc.box_low) / (sc.box_high - sc.box_low)
    hist = np.stack([np.histogram(unit[:, i], bins=4, range=(0, 1))[0] for i in range(sc.nx)]) / len(unit)
    assert np.all(np.abs(hist - 0.25) < 0.04), hist  # ~4 sigma of 2000 independent walks


def test_split_is_one_in_ten_by_trajectory_and_deterministic():
    manifest = {"split": {"seed": 3}}
    ids = np.arange(10_000)
    test = is_test(ids, manifest)
    assert test.sum() == 1000
    assert np.all(test.reshape(-1, 10).sum(axis=1) == 1)
    np.testing.assert_array_equal(test, is_test(ids, {"split": {"seed": 3}}))
    assert not np.array_equal(test, is_test(ids, {"split": {"seed": 4}}))
    np.testing.assert_array_equal(is_test(ids[::-1], manifest), test[::-1])


def test_dataset_layout_manifest_and_samples(reference):
    m = read_manifest(reference)
    assert m["complete"] and m["n_done"] == REF_COUNT and m["scenario"] == "hover_adaptive"
    assert m["N"] == N_TEST and m["seed"] == 7 and m["box"]["Mx_ext"] == [-0.04, 0.04]
    assert m["solver"]["ipopt"]["tol"] == 1e-8 and m["code_version"]
    assert len(m["shards"]) == REF_COUNT // 2 and all(len(s["sha256"]) == 64 for s in m["shards"])
    tr = load_trajectories(reference, "all", only_success=False)
    K = 2 * N_TEST + 1
    assert tr["x"].shape == (REF_COUNT, K, 19) and tr["u"].shape == (REF_COUNT, K, 4)
    assert tr["t"].shape == (REF_COUNT, K) and tr["status"].dtype.kind == "U"
    np.testing.assert_array_equal(np.sort(tr["traj_id"]), np.arange(REF_COUNT))
    np.testing.assert_allclose(tr["t"][:, -1], tr["T"])
    np.testing.assert_allclose(tr["x"][:, 0], tr["x0"])
    np.testing.assert_allclose(tr["x"][:, :, 16:], np.repeat(tr["x0"][:, None, 16:], K, axis=1))
    assert tr["success"].mean() >= 0.9
    X, U, traj = load_samples(reference, "all")
    assert X.dtype == np.float64 and X.shape == (tr["success"].sum() * K, 19) and U.shape == (len(X), 4)
    Xtr, _, ttr = load_samples(reference, "train")
    Xte, _, tte = load_samples(reference, "test")
    assert len(Xtr) + len(Xte) == len(X) and not set(ttr) & set(tte)
    assert np.all(is_test(tte, m)) and not np.any(is_test(ttr, m))


def test_killed_and_resumed_generation_equals_an_uninterrupted_one(reference, tmp_path):
    out = tmp_path / "ds"
    cmd = [sys.executable, "-m", "gcnet_training.dataset_cli", "generate", "--scenario", REF["scenario"],
           "--count", str(REF_COUNT), "--out", str(out), "--workers", "2", "--seed", str(REF["seed"]),
           "--N", str(N_TEST), "--shard-size", str(REF["shard_size"]), "--no-progress"]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    n_done = 0
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if (out / "manifest.json").is_file():
                n_done = json.loads((out / "manifest.json").read_text())["n_done"]
                if n_done >= 2:
                    break
            time.sleep(0.02)
    finally:
        # the whole process group: the generator and its worker processes, mid-shard
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    partial = read_manifest(out)
    assert 2 <= partial["n_done"] < REF_COUNT, "the run finished before it could be killed"
    assert cli_main(cmd[3:]) == 0
    _assert_same_trajectories(out, reference)
    done = read_manifest(out)
    assert done["complete"] and len({s["index"] for s in done["shards"]}) == REF_COUNT // 2


def test_resume_adopts_unrecorded_shards_and_replaces_damaged_ones(reference, tmp_path):
    import shutil

    out = tmp_path / "ds"
    shutil.copytree(reference, out)
    m = read_manifest(out)
    m["shards"] = [s for s in m["shards"] if s["index"] != 3]  # killed between rename and manifest write
    (out / "manifest.json").write_text(json.dumps(m))
    (out / "shards" / "shard_00005.npz").write_bytes(b"truncated")  # damaged file
    (out / "shards" / ".shard_00006.npz.tmp123").write_bytes(b"partial")  # a write in flight
    generate(count=REF_COUNT, out=out, workers=1, progress=False, **REF)
    assert not list((out / "shards").glob(".*tmp*"))
    _assert_same_trajectories(out, reference)


def test_dask_cluster_gives_the_same_shards(reference, tmp_path):
    from distributed import LocalCluster

    out = tmp_path / "ds"
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        generate(count=4, out=out, progress=False, scheduler=cluster.scheduler_address, **REF)
    got, ref = _shards(out), _shards(reference)
    assert sorted(got) == [0, 1]
    for i in got:
        np.testing.assert_array_equal(got[i]["x"], ref[i]["x"])
        np.testing.assert_array_equal(got[i]["u"], ref[i]["u"])


def test_failed_solves_are_recorded_and_never_sampled(tmp_path, monkeypatch):
    # too few iterations for some problems: IPOPT stops with Maximum_Iterations_Exceeded
    monkeypatch.setitem(ocp_module.BASE_IPOPT_OPTIONS, "max_iter", 20)
    out = tmp_path / "ds"
    generate("hover_nominal", 6, out, workers=1, N=N_TEST, shard_size=3, seed=1, progress=False)
    tr = load_trajectories(out, "all", only_success=False)
    assert (~tr["success"]).any() and tr["success"].any()
    assert set(tr["status"][~tr["success"]]) <= {"Maximum_Iterations_Exceeded", "Constraint_Violation"}
    m = read_manifest(out)
    assert m["n_success"] == tr["success"].sum() and m["solver"]["ipopt"]["max_iter"] == 20
    _, _, traj = load_samples(out, "all")
    assert set(traj) == set(tr["traj_id"][tr["success"]])
    _, _, traj_all = load_samples(out, "all", only_success=False)
    assert set(traj_all) == set(tr["traj_id"])


def test_bad_requests_give_clear_errors(reference, tmp_path):
    with pytest.raises(OcpScenarioError, match="unknown scenario 'hover_fast'"):
        generate("hover_fast", 10, tmp_path / "a", progress=False)
    for count in (0, -3, 2.5, True):
        with pytest.raises(DatasetError, match="count must be an integer >= 1"):
            generate("hover_nominal", count, tmp_path / "a", progress=False)
    with pytest.raises(DatasetError, match="workers must be"):
        generate("hover_nominal", 10, tmp_path / "a", workers=0, progress=False)
    with pytest.raises(DatasetError, match="walk_step"):
        generate("hover_nominal", 10, tmp_path / "a", walk_step=0.0, progress=False)
    (tmp_path / "file").write_text("x")
    with pytest.raises(DatasetError, match="not a directory"):
        generate("hover_nominal", 10, tmp_path / "file", progress=False)
    # continuing a dataset with other settings would mix two datasets
    with pytest.raises(DatasetError, match="manifest key 'seed'"):
        generate(count=REF_COUNT, out=reference, progress=False, **{**REF, "seed": 8})
    with pytest.raises(DatasetError, match="manifest key 'scenario'"):
        generate(count=REF_COUNT, out=reference, progress=False, **{**REF, "scenario": "hover_nominal"})
    with pytest.raises(DatasetError, match="split must be"):
        load_samples(reference, "validation")
    with pytest.raises(DatasetError, match="no dataset manifest"):
        load_samples(tmp_path / "nothing")


def test_cli_errors_and_reports(reference, tmp_path, capsys):
    assert cli_main(["generate", "--scenario", "hover", "--count", "5", "--out", str(tmp_path / "x")]) == 2
    assert "unknown scenario 'hover'" in capsys.readouterr().err
    assert cli_main(["generate", "--scenario", "hover_nominal", "--count", "-1", "--out", str(tmp_path / "x")]) == 2
    assert "count must be an integer >= 1" in capsys.readouterr().err
    # rerunning a finished dataset is a no-op that reports it
    assert cli_main(["generate", "--scenario", REF["scenario"], "--count", str(REF_COUNT), "--out", str(reference),
                     "--seed", "7", "--N", str(N_TEST), "--shard-size", "2", "--no-progress"]) == 0
    assert f"{REF_COUNT}/{REF_COUNT} trajectories" in capsys.readouterr().out
    plots = tmp_path / "plots"
    assert cli_main(["summary", str(reference), "--plots", str(plots)]) == 0
    assert "converged" in capsys.readouterr().out
    assert (plots / "histograms.png").stat().st_size > 1000 and (plots / "trajectories.png").is_file()
    rc = cli_main(["validate", str(reference), "--sample", "2", "--json"])
    report = json.loads(capsys.readouterr().out)
    assert report["terminal"]["n_failed"] == 0 and report["terminal"]["max_residual"] < 1e-6
    assert report["finer_grid"]["n_converged_fine"] == 2 and report["finer_grid"]["N_fine"] == 2 * N_TEST
    # at N = 20 the energy is within a fraction of a percent of N = 40 (0.2% is the N = 100 goal)
    assert report["finer_grid"]["energy_rel_diff_max_abs"] < 0.01
    assert rc in (0, 1) and report["passed"] == (rc == 0)


def test_validation_catches_a_trajectory_that_misses_its_target(reference, tmp_path):
    import shutil

    from gcnet_training.dataset import write_manifest, write_shard
    from gcnet_training.validation import terminal_check

    out = tmp_path / "ds"
    shutil.copytree(reference, out)
    assert terminal_check(out)["n_failed"] == 0
    m = read_manifest(out)
    entry, arrays = next(iter(iter_shards(out)))
    arrays["x"][0, -1, 0] += 1e-3  # ends 1 mm off the target
    m["shards"] = [s for s in m["shards"] if s["index"] != entry["index"]] + [write_shard(out, entry["index"], arrays)]
    write_manifest(out, m)
    report = terminal_check(out)
    assert report["n_failed"] == 1 and report["worst_traj_id"] == int(arrays["traj_id"][0])
    assert report["max_residual"] == pytest.approx(1e-3, rel=1e-6)


def test_near_region_dataset_joins_the_full_one_in_training(reference, tmp_path):
    from gcnet_training.train import load_training_data

    near = tmp_path / "near"
    generate(load_ocp_scenario("hover_adaptive", region="near"), 20, near, workers=1, seed=8, N=N_TEST,
             shard_size=10, progress=False)
    m = read_manifest(near)
    assert m["region"] == "near" and m["box"]["x"] == [-0.6, 0.6]
    assert np.all(np.abs(np.concatenate([a["x0"][:, 0] for _, a in iter_shards(near)])) <= 0.6)
    # the same dataset folder refuses to continue under another region's box
    with pytest.raises(DatasetError, match="manifest key 'box'"):
        generate("hover_adaptive", 20, near, workers=1, seed=8, N=N_TEST, shard_size=10, progress=False)
    one = load_training_data(reference)
    both = load_training_data([reference, near])
    assert len(both.x_train) == len(one.x_train) + len(load_samples(near, "train")[0])
    assert len(both.x_test) == len(one.x_test) + len(load_samples(near, "test")[0])
    assert both.manifest_sha256 == one.manifest_sha256 and both.shard_files == one.shard_files
    (e,) = both.extra
    assert e["region"] == "near" and e["data_dir"] == str(near) and e["n_traj_train"] + e["n_traj_test"] == 20
    assert both.fingerprint() != one.fingerprint()
    other = tmp_path / "nominal"
    generate("hover_nominal", 2, other, workers=1, seed=8, N=N_TEST, shard_size=2, progress=False)
    with pytest.raises(ValueError, match="holds scenario 'hover_nominal'.*'hover_adaptive'"):
        load_training_data([reference, other])
    with pytest.raises(ValueError, match="given twice"):
        load_training_data([reference, reference])
    # a dataset of the same scenario solved for another target (an edited target spec) is another problem
    import shutil

    moved = tmp_path / "moved"
    shutil.copytree(near, moved)
    man = json.loads((moved / "manifest.json").read_text())
    man["target"]["psi"] = 0.5
    (moved / "manifest.json").write_text(json.dumps(man))
    with pytest.raises(ValueError, match="solved for the target .*one problem"):
        load_training_data([reference, moved])


def test_repeat_weighs_a_dataset_in_training_but_not_in_the_test_split(reference, tmp_path):
    from gcnet_training.train import load_training_data

    near = tmp_path / "near_r"
    generate(load_ocp_scenario("hover_adaptive", region="near"), 10, near, workers=1, seed=9, N=N_TEST,
             shard_size=10, progress=False)
    plain = load_training_data([reference, near])
    heavy = load_training_data([reference, near], repeat=[1, 3])
    n_near = len(load_samples(near, "train")[0])
    assert len(heavy.x_train) == len(plain.x_train) + 2 * n_near
    assert len(heavy.x_test) == len(plain.x_test) and heavy.extra[0]["repeat"] == 3
    np.testing.assert_array_equal(heavy.x_train[-n_near:], plain.x_train[-n_near:])
    assert heavy.fingerprint() != plain.fingerprint()
    for bad in ([1], [1, 0]):
        with pytest.raises(ValueError, match="repeat needs one integer >= 1 per dataset folder"):
            load_training_data([reference, near], repeat=bad)
