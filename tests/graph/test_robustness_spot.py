"""Graph spot checks of a robustness map: a safe and a failing point of the nominal hover network's
roll-moment map flown through the ROS 2 graph from the map point's own first draw (at rest at its
position and heading) agree with the batch simulator flown from the same start."""
import pytest

from flight_analysis.intervals import difference
from flight_campaigns.robustness_spot import spot_check


@pytest.mark.parametrize("value, expect", [(0.02, 1), (0.1, 0)])
def test_graph_and_batch_agree_on_a_safe_and_a_failing_point(tmp_path, value, expect):
    r = spot_check("hover_nominal", "moment", value, tmp_path, starts=1)
    b, g = r["batch"], r["graph"]
    assert (b["k"], b["n"]) == (expect, 1)                        # the point is what the test says it is
    assert (g["k"], g["n"], g["crashes"]) == (b["k"], 1, b["crashes"])
    d, lo, hi = difference(g["k"], g["n"], b["k"], b["n"])
    assert d == 0 and lo < 0 < hi
    f = r["flights"][0]
    assert f["graph"]["bag"] and len(f["start"]) == 3
