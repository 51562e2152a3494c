"""flight-experiment --jobs: flights in parallel (own processes and ROS domains), sweeps still end
at their first crash, and a second run resumes from the recorded flights without flying again."""
import json

from flight_campaigns.experiments import run_experiments

EXPS = {"tiny": {"description": "a lone hover and a DFBC alpha sweep that crashes near alpha 2.5",
                 "flights": {"hover": {"scenario": "hover_point", "set": {"duration": 1.0}},
                             "dfbc": {"scenario": "track_dfbc", "set": {"duration": 2.5},
                                      "sweep": {"param": "alpha", "start": 1.5, "step": 0.5, "max": 3.5}}}}}


def test_parallel_flights_keep_the_sweep_semantics_and_resume(tmp_path, capsys):
    res = run_experiments(["tiny"], EXPS, tmp_path, jobs=2)["tiny"]
    names = [f.name for f, _ in res]
    crashed = [s["crashed"] for _, s in res]
    assert names[0] == "hover" and not crashed[0]
    sweep = [(f.sweep_value, s["crashed"]) for f, s in res[1:]]
    values = [v for v, _ in sweep]
    assert values == sorted(values) and values[0] == 1.5
    # every value up to the first crash, the crash last, nothing flown beyond it is kept
    assert [c for _, c in sweep] == [False] * (len(sweep) - 1) + [True]
    kept = sorted(p.name for p in (tmp_path / "tiny").glob("*.run"))
    assert kept == sorted(f"{n}.run" for n in names)
    assert all(json.loads((tmp_path / "tiny" / k / "summary.json").read_text()) for k in kept)
    capsys.readouterr()
    again = run_experiments(["tiny"], EXPS, tmp_path, jobs=2)["tiny"]
    assert [f.name for f, _ in again] == names
    assert capsys.readouterr().out.count("(recorded earlier)") == len(names)
