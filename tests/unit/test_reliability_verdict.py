"""The fault matrix's "as defined" verdict (flight_campaigns.reliability.verdict), fed synthetic
records: for each expected outcome one that must pass and the ways it must fail; and every case of
config/reliability.yaml named by a test that flies it."""
from __future__ import annotations

import ast
import json
from pathlib import Path

import pytest

from flight_campaigns.reliability import load_matrix, streams_cell, verdict, write_report

TESTS = Path(__file__).resolve().parents[1]
GOOD_EV = {"readable": True, "lost": 0, "identical": None}


def _fault(label="drop imu", fault="drop", after=0, first=1.0, recovered=1.06, **extra):
    return {"index": 0, "label": label, "fault": fault, "at": 1.0, "duration": 0.05,
            "first_failsafe_t": first, "failsafe_after_periods": after, "recovered_t": recovered, **extra}


def _rec(faults=(), end="duration", crashed=False, error=None, deaths=(), respawns=(), foreign=0,
         out_of_tick=0, streams=None, compose=None):
    s = {"end": end, "crashed": crashed, "failsafes": sum(f.get("first_failsafe_t") is not None for f in faults),
         "wall_s": 5.0, "faults": {"faults": list(faults), "node_deaths": list(deaths), "respawns": list(respawns),
                                    "refused_cmds": {"foreign": foreign, "out_of_tick": out_of_tick}},
         "streams_refused": streams or {}}
    if compose:
        s["compose"] = compose
    return {"summary": s, "error": error}


def _spec(expect="recover", n_faults=1, **extra):
    faults = [{"kind": "drop", "topic": "imu", "at": 1.0, "duration": 0.05}] * n_faults
    return {"scenario": "hover_point", "expect": expect, "compare": extra.pop("compare", None),
            "set": {"duration": 3.0, "faults": faults, **extra}}


def test_recover_passes_when_flown_to_the_end_with_each_failsafe_in_time_and_cleared():
    row = verdict("c", _spec(), _rec([_fault()]), GOOD_EV)
    assert row["ok"] and row["outcome"] == "recovered" and row["failsafe_after_periods"] == [0]
    # a fault that needed no failsafe (a pose dropout the EKF dead-reckons through) is fine too
    assert verdict("c", _spec(), _rec([_fault(after=None, first=None, recovered=None)]), GOOD_EV)["ok"]


@pytest.mark.parametrize("rec, ev, outcome", [
    (_rec([_fault()], end="crash", crashed=True), GOOD_EV, "crash"),
    (_rec([_fault(after=2)]), GOOD_EV, "not recovered"),                      # failsafe two periods late
    (_rec([_fault(recovered=None)]), GOOD_EV, "not recovered"),               # failsafe never cleared
    (_rec([_fault()], end="interrupted", error="node 'ekf' died (exit code -9)"), GOOD_EV, "ended"),
    (_rec([_fault()]), {**GOOD_EV, "lost": 3}, "recovered"),                  # ticks lost before the fault
    (_rec([_fault()]), {**GOOD_EV, "readable": False}, "recovered"),          # bag not readable
    (_rec([]), GOOD_EV, "recovered"),                                         # the fault not recorded
], ids=["crash", "late failsafe", "not cleared", "ended", "lost ticks", "unreadable bag", "fault unrecorded"])
def test_recover_fails(rec, ev, outcome):
    row = verdict("c", _spec(), rec, ev)
    assert not row["ok"] and row["outcome"] == outcome


def test_continue_needs_a_death_a_failsafe_in_time_and_no_error():
    died = [{"node": "moment_estimator", "t": 1.0, "exit_code": -9, "policy": "continue"}]
    spec = _spec("continue", on_death={"moment_estimator": "continue"})
    row = verdict("c", spec, _rec([_fault()], deaths=died), GOOD_EV)
    assert row["ok"] and row["outcome"] == "flew on without it to its end"
    assert row["policy"] == "moment_estimator: continue"
    crash = verdict("c", spec, _rec([_fault()], end="crash", crashed=True, deaths=died), GOOD_EV)
    assert crash["ok"] and crash["outcome"] == "flew on without it to a crash"   # allowed: degraded
    for bad in (_rec([_fault()]),                                               # nobody died
                _rec([_fault(after=None, first=None, recovered=None)], deaths=died),   # no failsafe
                _rec([_fault(after=3)], deaths=died),
                _rec([_fault()], deaths=died, error="node 'ekf' died (exit code 0)")):
        row = verdict("c", spec, bad, GOOD_EV)
        assert not row["ok"] and row["outcome"] == "stopped"


def test_end_needs_the_error_naming_a_death():
    spec = _spec("end")
    assert verdict("c", spec, _rec([_fault()], end=None, error="node 'ekf' died (exit code 0)"), GOOD_EV)["ok"]
    for bad in (_rec([_fault()]), _rec([_fault()], error="flight-run: the plant did not start")):
        row = verdict("c", spec, bad, GOOD_EV)
        assert not row["ok"] and row["outcome"] == "flew on"


def test_unchanged_needs_identical_streams_and_a_finished_flight():
    spec = _spec("unchanged", compare="baseline")
    same = {**GOOD_EV, "identical": True}
    row = verdict("c", spec, _rec([_fault(after=None, first=None, recovered=None)]), same)
    assert row["ok"] and row["outcome"] == "identical to baseline"
    differs = verdict("c", spec, _rec([_fault(after=None, first=None, recovered=None)]), {**GOOD_EV, "identical": False})
    assert not differs["ok"] and differs["outcome"] == "differs from baseline"
    assert not verdict("c", spec, _rec([_fault()], end="crash", crashed=True), same)["ok"]


def test_a_rogue_case_needs_every_command_it_sent_refused():
    spec = _spec("unchanged", compare="baseline")
    rogue = _fault("rogue rotor_cmd (signed)", "rogue", after=None, first=None, recovered=None, sent=500)
    gate = {"/rotor_cmd": {"reasons": {"unknown sender": 500}, "by": ["plant", "recorder"]}}
    same = {**GOOD_EV, "identical": True}
    row = verdict("c", spec, _rec([rogue], foreign=500, streams=gate, compose="separate"), same)
    assert row["ok"] and row["rogue_sent"] == 500 and row["refused_foreign"] == 500
    assert row["compose"] == "separate" and row["streams_refused"] == {"/rotor_cmd": {"unknown sender": 500}}
    assert not verdict("c", spec, _rec([rogue], foreign=499), same)["ok"]            # one obeyed or lost
    assert not verdict("c", spec, _rec([{**rogue, "sent": 0}], foreign=0), same)["ok"]   # it never attacked
    assert verdict("c", _spec(), _rec([_fault()]), GOOD_EV)["rogue_sent"] is None


def test_the_arrangement_is_the_flight_s_or_else_the_case_s():
    assert verdict("c", _spec(), _rec([_fault()]), GOOD_EV)["compose"] == "all"
    assert verdict("c", _spec(compose="separate"), _rec([_fault()]), GOOD_EV)["compose"] == "separate"
    assert verdict("c", _spec(), _rec([_fault()], compose="chain"), GOOD_EV)["compose"] == "chain"


def test_streams_cell_lists_each_topic_s_refusals_by_reason():
    assert streams_cell({}) == "-" and streams_cell({"/imu": {}}) == "-"
    assert (streams_cell({"/rotor_cmd": {"unsigned": 500}, "/imu": {"replay": 1, "bad tag": 2}})
            == "/imu: 2 bad tag, 1 replay; /rotor_cmd: 500 unsigned")


def test_the_report_says_no_for_a_case_without_a_readable_bag(tmp_path):
    """write_report judges every recorded case from its bag: a record whose bag is missing is not
    as defined, whatever its summary says."""
    matrix = load_matrix()
    name = "rogue_signed_separate"
    spec = matrix["cases"][name]
    rogue = _fault("rogue rotor_cmd (signed)", "rogue", after=None, first=None, recovered=None, sent=500)
    rec = _rec([rogue], foreign=500, compose="separate",
               streams={"/rotor_cmd": {"reasons": {"unknown sender": 500}, "by": ["plant", "recorder"]}})
    (tmp_path / "bags" / f"{name}.run").mkdir(parents=True)
    (tmp_path / "bags" / f"{name}.run" / "case.json").write_text(json.dumps(rec))
    path = write_report({"cases": {name: spec}, "soak": matrix["soak"]}, tmp_path / "bags", tmp_path / "reports")
    rows = [ln for ln in path.read_text().splitlines() if ln.startswith(f"| {name} |")]
    assert rows == [f"| {name} | separate | rogue rotor_cmd (signed) | end | - | differs from baseline | - | "
                    "500 / 0; 500 | /rotor_cmd: 500 unknown sender | 0 | **no** |"], rows
    assert "**1 faults tried, 0 handled as defined**" in path.read_text()
    assert json.loads((tmp_path / "reports" / "reliability" / "matrix.json").read_text())[0]["ok"] is False


#: every case of config/reliability.yaml -> the test that flies it (file::function)
CASE_TESTS = {
    "baseline": "faults/test_fault_matrix.py::baseline",
    "drop_state": "faults/test_fault_matrix.py::test_topic_faults_fail_safe_at_their_tick_and_recover",
    "corrupt_state_nan": "faults/test_fault_matrix.py::test_topic_faults_fail_safe_at_their_tick_and_recover",
    "corrupt_rotors_short": "faults/test_fault_matrix.py::test_topic_faults_fail_safe_at_their_tick_and_recover",
    "corrupt_state_past": "faults/test_fault_matrix.py::test_topic_faults_fail_safe_at_their_tick_and_recover",
    "corrupt_state_future": "faults/test_fault_matrix.py::test_topic_faults_fail_safe_at_their_tick_and_recover",
    "rogue_commander": "faults/test_fault_matrix.py::test_a_rogue_commander_and_a_starved_estimator_change_nothing_in_lockstep",
    "starve_ekf": "faults/test_fault_matrix.py::test_a_rogue_commander_and_a_starved_estimator_change_nothing_in_lockstep",
    "kill_ekf_respawn": "faults/test_fault_matrix.py::test_a_killed_estimator_fails_safe_and_is_respawned",
    "kill_ekf_end": "faults/test_fault_matrix.py::test_a_node_death_ends_the_run_by_default_with_the_bag_kept",
    "freeze_ekf": "faults/test_fault_matrix.py::test_frozen_nodes_of_the_dfbc_graph",
    "dfbc_freeze_ekf": "faults/test_fault_matrix.py::test_frozen_nodes_of_the_dfbc_graph",
    "drop_imu": "faults/test_matrix_cases.py::test_matrix_cases_as_defined",
    "drop_pose": "faults/test_matrix_cases.py::test_matrix_cases_as_defined",
    "corrupt_imu_nan": "faults/test_matrix_cases.py::test_matrix_cases_as_defined",
    "corrupt_cmd_nan": "faults/test_matrix_cases.py::test_matrix_cases_as_defined",
    "freeze_controller": "faults/test_matrix_cases.py::test_matrix_cases_as_defined",
    "kill_controller_respawn": "faults/test_matrix_cases.py::test_matrix_cases_as_defined",
    "kill_moment_respawn": "faults/test_matrix_cases.py::test_matrix_cases_as_defined",
    "kill_moment_continue": "faults/test_matrix_cases.py::test_matrix_cases_as_defined",
    "rogue_commander_separate": "faults/test_matrix_cases.py::test_a_rogue_commander_in_each_arrangement",
    "rogue_signed_separate": "faults/test_matrix_cases.py::test_a_rogue_commander_in_each_arrangement",
}


def test_every_case_of_the_matrix_is_flown_by_a_test():
    cases = set(load_matrix()["cases"])
    assert cases == set(CASE_TESTS), (sorted(cases - set(CASE_TESTS)), sorted(set(CASE_TESTS) - cases))
    for where in set(CASE_TESTS.values()):
        path, func = where.split("::")
        tree = ast.parse((TESTS / path).read_text())
        assert func in {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef)}, where
