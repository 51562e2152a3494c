"""A second real vehicle in the graph (issue 30, item 2): the Crazyflie 2.1 (its vehicle file)
flown by the DFBC on the track at its scale, through every node, judged from its bag."""
import numpy as np

from flight_analysis.bag_reader import read_flight
from flight_bringup.launcher import run_scenario
from flight_bringup.scenario import load_scenario
from quad_model import load_params


def test_the_crazyflie_flies_the_dfbc_track_at_its_scale(tmp_path):
    run = run_scenario(load_scenario("track_dfbc_crazyflie", {"duration": 5.0}), tmp_path, "cf", progress=False)
    s = run.summary
    assert s["end"] == "duration" and not s["crashed"] and s["cmd_timeouts"] == 0 and s["failsafes"] == 0
    f = read_flight(run.bag)
    lim = load_params(vehicle="crazyflie").limits("waypoint")
    assert f.rotor_limits() == (lim.w_min, lim.w_max)       # the plant flew the Crazyflie's rotors
    idx = np.searchsorted(f.truth.t, f.reference.t)
    ok = idx < len(f.truth.t)
    err = np.linalg.norm(f.truth.v[idx[ok], 0:3] - f.reference.v[ok, 0:3], axis=1)
    assert ok.sum() > 2000 and err.max() < 0.05               # on its plan, through the EKF
    moved = np.sum(np.linalg.norm(np.diff(f.truth.v[:, 0:3], axis=0), axis=1))
    assert moved > 4.0                                         # it flew the track, not a hover
    # at its scale: corners at x = +-1 m (the plan swings ~0.3 m past them), not the Bebop's +-2 m
    assert np.abs(f.truth.v[:, 0]).max() < 1.6
