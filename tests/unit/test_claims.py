"""The claims table reads its verdicts from the flights' facts, judged by the pre-registered rules of
config/verdicts.yaml, which it prints beside each verdict; figures a rule must not pass do not."""
import pytest

from flight_analysis.experiment_reports import claims, sag_claim_lines
from flight_campaigns.verdicts import load_verdicts, verdicts
from quad_model.schema import SchemaError

RULES = verdicts().claims


def _track(best_alpha: float, fail_alpha: float, fail_at_limit: float, gcnet_finished: bool = True,
           gcnet_energy: float = 22.0, gcnet_time: float = 15.0) -> dict:
    dfbc = {}
    a = 0.9
    while a <= fail_alpha + 1e-9:
        fin = a <= best_alpha + 1e-9
        dfbc[f"dfbc_alpha_{a:.2f}"] = {"finished": fin, "crashed": not fin, "time_4": 16.0 / a if fin else None,
                                       "energy_4": 25.0 if fin else None, "energy_4_speeds": 23.5 if fin else None,
                                       "worst_rotor": 4, "saturation": 0.0, "at_limit_rotor": 4,
                                       "at_limit": 0.1 if fin else fail_at_limit}
        a = round(a + 0.05, 2)
    return {"dfbc": dfbc, "gcnet": {"finished": gcnet_finished, "time_4": gcnet_time, "energy_4": 26.0,
                                    "energy_4_speeds": gcnet_energy, "crashed": False, "saturation": 0.01,
                                    "worst_rotor": 4, "at_limit": 0.5, "at_limit_rotor": 4}}


def _row(table: list[str], n: str) -> str:
    return next(r for r in table if r.startswith(f"| {n} |"))


def test_claim_5b_holds_when_every_part_of_its_rule_holds_and_prints_the_rule():
    facts = {"robustness": _track(1.7, 1.75, 0.7),
             "robustness_gap": {**_track(1.0, 1.05, 0.79), "gap": "weak rotors"}}
    row = _row(claims(facts, RULES), "5b")
    assert "weak rotors" in row and "last finishing DFBC alpha: 1.0;" in row
    assert "rotor 4 at the plant's limit in 79%" in row and row.endswith("| yes |")
    assert RULES.weight_fails_early.text() in row and "[0.95, 1.05]" in row
    assert _row(claims(facts, RULES), "5").endswith("| no |")            # the ideal plant finishes to 1.7


@pytest.mark.parametrize("why, facts", [
    # the old rule (last finisher <= 1.10, no lower bound) passed these; the pre-registered one must not
    ("last finisher beyond the paper's alpha by two steps", _track(1.10, 1.15, 0.8)),
    ("last finisher far below the paper's alpha", _track(0.90, 0.95, 0.8)),
    ("G&CNet uses more energy (rotor speeds) than a finishing DFBC", _track(1.0, 1.05, 0.8, gcnet_energy=23.86)),
    ("G&CNet slower than the fastest finishing DFBC", _track(1.05, 1.10, 0.8, gcnet_time=16.77)),
    ("failing DFBC's rotor seldom at the plant's limit", _track(1.0, 1.05, 0.15)),
    ("the G&CNet does not finish", _track(1.0, 1.05, 0.8, gcnet_finished=False)),
])
def test_claim_5b_rule_refuses_figures_that_must_not_pass(why, facts):
    assert _row(claims({"robustness_gap": {**facts, "gap": "g"}}, RULES), "5b").endswith("| no |"), why


def test_the_committed_5b_flights_do_not_pass_the_pre_registered_rule():
    """The robustness_gap flights as reports/facts.json held them before this rule: DFBC 1.05
    finishes (lap 4 16.13 s), 1.10 crashes; G&CNet lap 4 16.77 s, E from rotor speeds 23.86
    against DFBC 1.05's 23.51 (issue 28): slower and costlier, so no."""
    f = _track(1.05, 1.10, 0.85, gcnet_energy=23.86, gcnet_time=16.77)
    f["dfbc"]["dfbc_alpha_1.05"].update(time_4=16.13, energy_4_speeds=23.51)
    assert _row(claims({"robustness_gap": {**f, "gap": "g"}}, RULES), "5b").endswith("| no |")


def test_a_rule_needing_a_figure_the_facts_lack_gives_no_verdict_unless_another_part_fails():
    f = _track(1.0, 1.05, 0.8)
    for v in f["dfbc"].values():
        v.pop("at_limit")          # facts written before saturation against the plant's limit
    row = _row(claims({"robustness_gap": {**f, "gap": "g"}}, RULES), "5b")
    assert row.endswith("| n/a |") and "report again from the bags" in row
    assert "its share of commands at the plant's limit not in the facts" in row and "None" not in row
    late = _track(1.7, 1.75, 0.8)  # the ideal plant's flights: the last finisher alone says no
    for v in late["dfbc"].values():
        v.pop("at_limit")
    assert _row(claims({"robustness": late}, RULES), "5").endswith("| no |")
    assert _row(claims({}, RULES), "5b").endswith("| n/a |")


def test_claim_4_uses_the_energy_its_rule_names():
    w = _track(1.75, 1.8, 0.0, gcnet_energy=30.0)      # from rotor speeds it would lose
    w["gcnet"]["energy_4"] = 19.0
    assert RULES.track_energy.energy == "commands"
    assert _row(claims({"waypoint_track": w}, RULES), "4").endswith("| yes |")
    speeds = RULES.model_copy(update={"track_energy": RULES.track_energy.model_copy(update={"energy": "rotor_speeds"})})
    assert _row(claims({"waypoint_track": w}, speeds), "4").endswith("| no |")


def test_a_malformed_rules_file_is_one_line_naming_the_key(tmp_path):
    bad = tmp_path / "v.yaml"
    text = (load_verdicts.__globals__["VERDICTS_FILE"]).read_text()
    bad.write_text(text.replace("saturation_limit: plant", "saturation_limit: planet"))
    with pytest.raises(SchemaError, match=r"claims.weight_fails_early.saturation_limit: input should be 'plant' or "
                                          r"'model'"):
        load_verdicts(bad)
    bad.write_text(text.replace("min: 0.95, max: 1.05", "min: 1.05, max: 0.95"))
    with pytest.raises(SchemaError, match=r"last_finishing_alpha.max: must be >= min \(1.05\)"):
        load_verdicts(bad)
    # a range of steps that ends before it starts would fly an empty sag curve: refused too
    bad.write_text(text.replace("sag_percent: {start: 0, step: 1, max: 40}", "sag_percent: {start: 40, step: 1, max: 0}"))
    with pytest.raises(SchemaError, match=r"sag_curve.sag_percent.max: must be >= start \(40\)"):
        load_verdicts(bad)


def test_claim_5_as_it_is_names_the_fitted_sag_and_the_gcnet_margin():
    curve = {"sags": [18, 19, 20, 21, 22], "step": 1, "starts": 10, "paper_first_failing_alpha": 1.05,
             "dfbc_first_failing_alpha": [1.2, 1.15, 1.05, 1.05, 1.0], "gcnet_first_failing_sag": 23}
    text = " ".join(sag_claim_lines(curve))
    assert "battery sag (rotors that cannot reach the model's top speed) of 20-21 %" in text
    assert "That sag is fitted" in text and "No citable figure" in text
    assert "first fails at 23 % sag: a margin of 2 percentage points" in text
    none = " ".join(sag_claim_lines({**curve, "dfbc_first_failing_alpha": [1.2] * 5, "gcnet_first_failing_sag": None}))
    assert "of none of the sags flown" in none and "finishes at every sag flown (up to 22 %)" in none
    one = " ".join(sag_claim_lines({**curve, "dfbc_first_failing_alpha": [1.2, 1.15, 1.1, 1.05, 1.0]}))
    assert "top speed) of 21 % (" in one and "a margin of 2 percentage points" in one
