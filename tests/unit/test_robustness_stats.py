"""The robustness maps' statistics: fresh draws per point and seed set, the track starts' box, the
failure classes, the tolerated range read from the interval's lower end, the report's intervals
and spot-check differences, and the sag curve's figures."""
import json

import numpy as np

from flight_campaigns.robustness_flights import (hover_states, outcomes, point_rng, steady_offset,
                                               track_start_states)
from flight_campaigns.robustness_points import crossings, pooled, tolerated
from flight_campaigns.verdicts import verdicts
from quad_model import hover_state, load_params


def test_every_point_and_seed_set_draws_fresh_starts_and_the_same_for_every_controller():
    a = hover_states(50, False, rng=point_rng(0, "kw", 10))
    assert np.array_equal(a, hover_states(50, False, rng=point_rng(0, "kw", 10)))        # reproducible
    for other in (point_rng(1, "kw", 10), point_rng(0, "kw", 15), point_rng(0, "mass", 10)):
        b = hover_states(50, False, rng=other)
        assert not np.any(np.all(np.isclose(a, b), axis=1))                               # no start shared


def test_track_starts_fill_the_pre_registered_box_not_five_centimetres():
    p = load_params()
    box = verdicts().maps.track_start_box
    x = track_start_states(400, p, point_rng(0, "kw", 0))
    centre = hover_state(p, [-2.0, -1.5, -1.5], 0.0)
    off = x - centre
    assert np.all(np.abs(off[:, 0:3]) <= np.array(box.position_m) + 1e-12)
    assert np.all(np.abs(off[:, 12:16]) <= box.rotor_rpm + 1e-9)
    # spread over the box, not within 5 cm of the corner as the earlier maps' starts
    assert np.abs(off[:, 0]).max() > 0.18 and np.mean(np.linalg.norm(off[:, 0:3], axis=1) > 0.05) > 0.8
    assert np.abs(off[:, 3:12]).max() > 0.0


def test_a_failed_flight_is_the_first_class_that_fits():
    ok = np.array([1, 0, 0, 0, 0, 0], bool)
    crashed = np.array([0, 1, 0, 0, 0, 1], bool)
    at_limit = np.array([0.0, 0.5, 0.5, 0.1, 0.1, 0.0])
    off = steady_offset(np.array([0.0, 0.2, 0.2, 0.2, 0.8, 0.2]), np.array([0.0, 0.05, 0.05, 0.05, 0.0, 0.05]))
    assert list(off) == [True, True, True, True, False, True]
    assert outcomes(ok, crashed, at_limit, off) == {"success": 1, "crash": 2, "saturation": 1, "offset": 1,
                                                   "no_reach": 1}
    assert outcomes(ok, crashed)["no_reach"] == 3                # no commands, no hover: neither class


def _pt(v, k, n=200, c="c", axis="kw", s=0):
    return {"controller": c, "axis": axis, "value": v, "k": k, "n": n, "seed_set": s, "crashes": n - k,
            "arrival_median_s": 1.5, "energy_median": 2.0, "final_error_median_m": 0.01,
            "success": k / n, "outcomes": {"success": k, "crash": n - k, "saturation": 0, "offset": 0, "no_reach": 0}}


def test_the_tolerated_range_needs_the_interval_above_the_criterion_not_the_rate():
    """185 of 200 (92.5 %) is above 90 % but its interval reaches down to 88 %: not tolerated;
    195 of 200 is. The rate alone would pass both."""
    pts = pooled([_pt(-10, 195), _pt(-5, 198), _pt(0, 200), _pt(5, 185), _pt(10, 199)])
    by = {p["value"]: p for p in pts}
    assert by[5]["success"] > 0.9 and by[5]["interval"][0] < 0.9 and by[-10]["interval"][0] > 0.9
    assert tolerated(pts, "c", "kw", 0.9) == (-10, 0)
    assert crossings(pts, "c", "kw", 0.9) == []                  # the rate itself never crosses


def test_seed_sets_pool_and_keep_their_spread():
    pts = pooled([_pt(0, 190, s=0), _pt(0, 170, s=1), _pt(0, 180, s=2)])
    assert len(pts) == 1 and (pts[0]["k"], pts[0]["n"]) == (540, 600)
    assert pts[0]["set_rates"] == [0.95, 0.85, 0.9] and pts[0]["outcomes"]["crash"] == 60


def test_the_report_prints_intervals_spot_differences_and_the_sag_curve(tmp_path):
    from flight_campaigns.robustness_report import write_report

    raw = [_pt(v, k, c=c, axis="kw", s=s) for c in ("hover_nominal", "hover_adaptive") for s in (0, 1)
           for v, k in ((-10, 150), (0, 200), (10, 196))]
    spots = [{"controller": "hover_nominal", "axis": "kw", "value": 0, "role": "safe",
              "batch": {"k": 20, "n": 20, "crashes": 0}, "graph": {"k": 20, "n": 20, "crashes": 0}},
             {"controller": "hover_nominal", "axis": "kw", "value": -10, "role": "edge",
              "batch": {"k": 19, "n": 20, "crashes": 0}, "graph": {"k": 5, "n": 20, "crashes": 0}}]
    alphas = lambda fail: [{"alpha": a, "k": 10 if a < fail else 3, "n": 10,
                            "interval": [0.72, 1.0] if a < fail else [0.11, 0.6]} for a in (0.95, 1.0, 1.05, 1.1)
                           if a <= fail]
    sag = {"dfbc": [{"sag": s, "starts": 10, "alphas": alphas(f), "first_failing_alpha": f}
                    for s, f in ((19, 1.1), (20, 1.05), (21, 1.05), (22, 1.0))],
           "gcnet": [{"sag": s, "k": 10 if s < 22 else 2, "n": 10, "interval": [0.72, 1.0] if s < 22 else [0.06, 0.5]}
                     for s in (19, 20, 21, 22)]}
    text = write_report(raw, tmp_path, spots, sag).read_text()
    assert "| hover_nominal | kw | 0 | 400 | 100% [99, 100] | 100-100% |" in text
    assert "| hover_nominal | kw | 10 | 400 | 98% [96, 99] |" in text
    assert "1 of 2 spot checks agree" in text and "**1 disagree: a finding" in text
    assert "| hover_nominal | kw | -10 | edge | 20 | 19/20 | 5/20 | -70 [" in text and "| **no** |" in text
    assert verdicts().maps.text() in text and "mocap_apply_delay" in text
    curve = json.loads((tmp_path / "robustness_maps" / "sag_curve.json").read_text())
    assert curve["dfbc_first_failing_alpha"] == [1.1, 1.05, 1.05, 1.0] and curve["gcnet_first_failing_sag"] == 22
    assert (tmp_path / "robustness_maps" / "sag_curve.png").is_file()
    assert (tmp_path / "robustness_maps" / "success.png").is_file()


def test_the_sag_search_flies_alphas_ascending_until_one_fails():
    """With the side weight, the DFBC finishes 0.70 and 0.75 without a sag (nothing fails, both
    flown), and under 30 % sag already fails at 0.70: the search stops after its first block."""
    from flight_campaigns.robustness_sag import ALPHA_BLOCK, fly_dfbc_sag

    ok = fly_dfbc_sag(0, 1, [0.7, 0.75])
    assert [a["alpha"] for a in ok["alphas"]] == [0.7, 0.75] and ok["first_failing_alpha"] is None
    assert all(a["k"] == 1 and a["interval"][1] == 1.0 for a in ok["alphas"])
    weak = fly_dfbc_sag(30, 1, [0.7, 0.75, 0.8, 0.85, 0.9, 0.95])
    assert weak["first_failing_alpha"] == 0.7 and len(weak["alphas"]) == ALPHA_BLOCK
    assert weak["alphas"][0]["outcomes"]["success"] == 0
