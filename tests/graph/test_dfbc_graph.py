"""DFBC flights through the graph: tracking at the default noise, and a mocap dropout flown through."""
import numpy as np

from flight_analysis.bag_reader import read_flight
from flight_analysis.metrics import tracking_error
from flight_bringup.launcher import run_scenario
from flight_bringup.scenario import load_scenario


def test_dfbc_flies_through_a_half_second_mocap_dropout(tmp_path):
    s = load_scenario("track_dfbc", {"duration": 5.0, "mocap": {"dropouts": [[2.0, 2.5]]}})
    res = run_scenario(s, tmp_path, "dropout", progress=False)
    f = read_flight(res.bag)
    assert not res.summary["crashed"] and res.summary["end"] == "duration"
    assert res.summary["cmd_timeouts"] == 0
    poses = f.counts["/optitrack/pose"]
    assert 5.0 * 120 * 0.85 < poses < 4.5 * 120 * 1.05        # the 0.5 s without poses
    # the estimate stays close to the truth through the dropout (IMU dead reckoning)
    idx = np.searchsorted(f.truth.t, f.state.t)
    err = np.linalg.norm(f.state.v[:, 0:3] - f.truth.v[idx, 0:3], axis=1)
    during = (f.state.t >= 2.0) & (f.state.t <= 2.6)
    assert err[during].max() < 0.05
    assert res.summary["estimator"]["position_rmse_m"] < 0.01
    track = tracking_error(f.reference.t, f.reference.v[:, 0:3], f.truth.t, f.truth.v[:, 0:3])
    assert track["max"] < 0.3
