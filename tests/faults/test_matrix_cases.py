"""The cases of config/reliability.yaml that tests/faults/test_fault_matrix.py does not fly, flown
as the matrix defines them (their scenario, faults, death policy and arrangement, read from the
file; only re-timed into short flights, several cases of one scenario and outcome one after
another in a flight) through the matrix's own machinery (``fly_case``), and judged by the
report's own verdict (``judge``: bag read back, faults recorded, nothing lost before the first,
each failsafe within one period, and the case's expected outcome)."""
from __future__ import annotations

import pytest

from flight_campaigns.reliability import fly_case, judge, load_matrix

MATRIX = load_matrix()["cases"]

#: flight -> (its cases, each case's first fault time [s], the flight's duration [s])
FLIGHTS = {
    "hover_faults": (["drop_imu", "corrupt_imu_nan", "corrupt_cmd_nan", "drop_pose", "freeze_controller",
                      "kill_controller_respawn"], [0.3, 0.4, 0.5, 0.6, 1.15, 1.45], 2.0),
    "moment_respawn": (["kill_moment_respawn"], [0.4], 1.0),
    "moment_continue": (["kill_moment_continue"], [0.4], 1.0),
}


def _combined(names: list[str], at: list[float], duration: float) -> dict:
    """One matrix case made of the named cases' faults, each case's shifted to begin at its time."""
    first = MATRIX[names[0]]
    faults, on_death = [], {}
    for name, t in zip(names, at):
        spec = MATRIX[name]
        assert (spec["scenario"], spec["expect"]) == (first["scenario"], first["expect"]), name
        own = spec["set"]["faults"]
        t0 = min(f["at"] for f in own)
        faults += [{**f, "at": round(t + f["at"] - t0, 6)} for f in own]
        on_death.update(spec["set"].get("on_death") or {})
    extra = {k: v for k, v in first["set"].items() if k not in ("faults", "on_death", "duration")}
    return {"scenario": first["scenario"], "expect": first["expect"], "compare": None,
            "set": {**extra, "duration": duration, "faults": faults, **({"on_death": on_death} if on_death else {})}}


@pytest.mark.parametrize("flight", list(FLIGHTS))
def test_matrix_cases_as_defined(tmp_path, flight):
    names, at, duration = FLIGHTS[flight]
    spec = _combined(names, at, duration)
    rec = fly_case(flight, spec, tmp_path)
    row = judge(flight, spec, rec, tmp_path)
    assert row["ok"], row
    assert row["fault_recorded"] and row["lost_before_fault"] == 0 and row["bag_readable"]
    # every case's faults flown, in order: each has its label in the row
    labels = row["fault"].split(", ")
    assert len(labels) == len(spec["set"]["faults"]), labels
    for name in names:
        f = MATRIX[name]["set"]["faults"][0]
        assert any(lb.startswith(f"{f['kind']} {f.get('node') or f.get('topic')}") for lb in labels), (name, labels)
    policies = list((spec["set"].get("on_death") or {}).values())
    assert row["respawns"] == policies.count("respawn"), row   # each respawned node came back once


@pytest.fixture(scope="module")
def rogue_out(tmp_path_factory):
    """Where the rogue cases and their shortened baseline fly (the baseline once)."""
    out = tmp_path_factory.mktemp("rogue")
    base = {**MATRIX["baseline"], "set": {**MATRIX["baseline"]["set"], "duration": ROGUE_FLIGHT}}
    fly_case("baseline", base, out)
    return out


#: s: the rogue flights (the rogue from ROGUE_AT for ROGUE_FOR)
ROGUE_FLIGHT, ROGUE_AT, ROGUE_FOR = 0.8, 0.2, 0.4


@pytest.mark.parametrize("case", ["rogue_commander_separate", "rogue_signed_separate"])
def test_a_rogue_commander_in_each_arrangement(rogue_out, case):
    """The separate arrangement (the composed rogue_commander case: test_fault_matrix.py): the
    rogue's every command refused and counted, the flight the baseline's bit for bit, and the
    plant's and the recorder's stream gates count each one by reason (unsigned, or 'unknown
    sender' for one signed with the run's key under the rogue's own name)."""
    spec = MATRIX[case]
    (rogue,) = spec["set"]["faults"]
    spec = {**spec, "set": {**spec["set"], "duration": ROGUE_FLIGHT,
                            "faults": [{**rogue, "at": ROGUE_AT, "duration": ROGUE_FOR}]}}
    rec = fly_case(case, spec, rogue_out)
    row = judge(case, spec, rec, rogue_out)
    assert row["ok"] and row["outcome"] == "identical to baseline", row
    sent = row["rogue_sent"]
    assert sent == round(ROGUE_FOR / 0.002) and row["refused_foreign"] >= sent, row
    assert row["compose"] == "separate"
    why = "unknown sender" if rogue.get("signed") else "unsigned"
    assert row["streams_refused"]["/rotor_cmd"] == {why: sent}, row["streams_refused"]
    assert {"plant", "recorder"} <= set(rec["summary"]["streams_refused"]["/rotor_cmd"]["by"])
