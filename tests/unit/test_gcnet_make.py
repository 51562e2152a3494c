"""gcnet-make (issue 30, item 3) end to end on a tiny budget: datasets for the Crazyflie, a training,
the verdict on fresh solved draws with its report, the vehicle in the model; an unmet criterion is
said as such (exit 1, the model kept), and the same command again reuses every finished stage."""
import json

import numpy as np
import onnx
import pytest

from gcnet_training.make import main, plan
from quad_model import load_params

TINY = ["--vehicle", "crazyflie", "--task", "hover", "--variant", "nominal", "--budget-minutes", "0.1",
        "--solves-per-s", "0.05", "--N", "20", "--rounds", "1", "--fresh", "12", "--workers", "1"]


def test_the_plan_splits_the_budget_by_the_solve_rate():
    p = plan(30, "hover")               # the benchmark's budget at the measured rate
    assert p.box + sum(p.regions.values()) == pytest.approx(30 * 60 * 9.0 * 0.40, rel=0.01)
    assert set(p.regions) == {"near", "rest"} and p.fresh == 1000
    assert plan(30, "waypoint").regions == {}
    with pytest.raises(ValueError, match="positive"):
        plan(0, "hover")


def test_a_tiny_make_for_the_crazyflie_runs_every_stage_and_says_its_verdict(tmp_path, capsys):
    out = tmp_path / "make"
    # a criterion no two-second network meets: the verdict must say so, not call it made
    code = main([*TINY, "--out", str(out), "--criterion", "1.0", "--energy-ratio", "1.0"])
    err = capsys.readouterr().err
    assert code == 1 and "NOT VERIFIED" in err, err
    rec = json.loads((out / "make.json").read_text())
    assert {"data_full", "data_near", "data_rest", "train_r0", "fresh"} <= set(rec["stages"])
    v = rec["verdict"]
    assert v["n"] >= 10 and not v["passed"] and (out / "eval" / "report.md").is_file()
    props = {p.key: p.value for p in onnx.load(v["model"]).metadata_props}
    assert (props["vehicle"], props["vehicle_hash"]) == ("crazyflie", load_params(vehicle="crazyflie").content_hash)
    assert rec["seconds_spent"] > 6.0 and "onpolicy1" not in rec["stages"]   # the budget was spent before a round
    assert rec["rounds_stopped"].startswith("round 1 not begun: it would take")
    # again: the stages' outputs are reused (the datasets are complete, nothing is solved again)
    before = {p: p.stat().st_mtime_ns for p in (out / "data").rglob("*.npz")}
    assert main([*TINY, "--out", str(out), "--criterion", "1.0", "--energy-ratio", "1.0"]) == 1
    assert {p: p.stat().st_mtime_ns for p in (out / "data").rglob("*.npz")} == before
    # another request in the same folder is refused in one line
    assert main([*TINY, "--out", str(out)]) == 2
    assert "holds a make of" in capsys.readouterr().err


def test_fresh_states_solved_in_parallel_chunks_are_the_serial_ones_and_resume(tmp_path, monkeypatch):
    from gcnet_training import evaluate as ev

    monkeypatch.setattr(ev, "FRESH_CHUNK", 2)
    args = ("hover_nominal", 5, 7, 20)
    serial = ev.solve_fresh(*args, log=lambda s: None, vehicle="crazyflie")
    cache = tmp_path / "fresh.npz"
    lines = []
    parallel = ev.solve_fresh(*args, cache=cache, log=lines.append, vehicle="crazyflie", workers=2)
    assert len(serial.x0) >= 4 and (parallel.x0 == serial.x0).all()
    assert (parallel.E_opt == serial.E_opt).all() and (parallel.T_opt == serial.T_opt).all()
    assert lines[-1].startswith("hover_nominal: solved 5/5")
    # a cache of the first chunk only (an interrupted run): the rest is solved, the chunk kept
    with np.load(cache) as z:
        part = {k: z[k] for k in z.files}
    np.savez(cache, **{k: (v[:2] if k in ("x0", "T", "energy", "success") else v) for k, v in part.items()})
    again = []
    resumed = ev.solve_fresh(*args, cache=cache, log=again.append, vehicle="crazyflie", workers=2)
    assert (resumed.E_opt == serial.E_opt).all() and again[0].startswith("hover_nominal: solved 4/5")
