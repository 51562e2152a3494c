"""Graph spot checks of a robustness map: a safe and a failing point of the nominal hover network's
roll-moment map flown through the ROS 2 graph (from 0.6 m off the target) agree with the batch
simulator's verdicts."""
import pytest

from flight_bringup.robustness_spot import spot_check


@pytest.mark.parametrize("value, expect", [(0.02, True), (0.1, False)])
def test_graph_and_batch_agree_on_a_safe_and_a_failing_point(tmp_path, value, expect):
    r = spot_check("hover_nominal", "moment", value, tmp_path)
    b, g = r["batch"], r["graph"]
    assert b["success"] is expect                          # the point is what the test says it is
    assert g["success"] == b["success"] and g["crashed"] == b["crashed"]
    # the graph flies with sensor noise and the EKF: final errors agree to 5 cm or 10 %
    assert abs(g["final_error_m"] - b["final_error_m"]) < max(0.05, 0.1 * b["final_error_m"])
    assert r["agree"] and r["compared"] == (["final_error_m"] if expect else [])
