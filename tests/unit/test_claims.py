"""The claims table reads its verdicts from the flights' facts: claim 5 under the found gap."""
from flight_analysis.experiments import claims


def _track(best_alpha: float, fail_alpha: float, fail_saturation: float, gcnet_finished: bool = True) -> dict:
    dfbc = {}
    a = 0.9
    while a <= fail_alpha + 1e-9:
        fin = a <= best_alpha + 1e-9
        dfbc[f"dfbc_alpha_{a:.2f}"] = {"finished": fin, "crashed": not fin, "time_4": 16.0 if fin else None,
                                       "energy_4": 25.0 if fin else None, "worst_rotor": 4,
                                       "saturation": 0.1 if fin else fail_saturation}
        a = round(a + 0.05, 2)
    return {"dfbc": dfbc, "gcnet": {"finished": gcnet_finished, "time_4": 16.8, "energy_4": 26.0, "crashed": False,
                                    "saturation": 0.01, "worst_rotor": 4}}


def _row(table: list[str], n: str) -> str:
    return next(r for r in table if r.startswith(f"| {n} |"))


def test_claim_5b_holds_when_the_dfbc_fails_early_with_a_saturated_rotor_and_the_gcnet_flies_on():
    facts = {"robustness": _track(1.7, 1.75, 0.7),
             "robustness_gap": {**_track(1.05, 1.1, 0.79), "gap": "weak rotors"}}
    row = _row(claims(facts), "5b")
    assert "weak rotors" in row and "largest finishing DFBC alpha: 1.05 (ideal plant with the weight: 1.7)" in row
    assert "rotor 4 saturated in 79%" in row and row.endswith("| yes |")
    assert _row(claims(facts), "5").endswith("| no |")            # the ideal plant's row is unchanged


def test_claim_5b_fails_when_the_dfbc_finishes_late_or_the_gcnet_does_not_finish():
    late = {"robustness_gap": {**_track(1.4, 1.45, 0.8), "gap": "g"}}
    assert _row(claims(late), "5b").endswith("| no |")
    lost = {"robustness_gap": {**_track(1.05, 1.1, 0.8, gcnet_finished=False), "gap": "g"}}
    assert _row(claims(lost), "5b").endswith("| no |")
    assert _row(claims({}), "5b").endswith("| n/a |")
