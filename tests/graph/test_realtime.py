"""Free-running (wall-clock) flight of the composed graph: ticks paced to real time, deadlines measured."""
import pytest

from flight_analysis.bag_reader import read_flight
from flight_bringup.launcher import run_scenario
from flight_bringup.scenario import load_scenario


@pytest.mark.exclusive
def test_free_running_flight_keeps_the_wall_clock_and_reports_its_deadlines(tmp_path):
    s = load_scenario("track_gcnet", {"duration": 10.0, "lockstep": False})
    res = run_scenario(s, tmp_path, "free", progress=False)
    sm = res.summary
    assert not sm["crashed"] and sm["end"] == "duration"
    assert sm["real_time_factor"] == pytest.approx(1.0, abs=0.02)   # sim time / wall time while flying
    tm = sm["timing"]
    assert tm["mode"] == "free-running"
    ticks = read_flight(res.bag).event("end")["ticks"]
    assert ticks == 5000
    lat, late = tm["cmd_latency_ms"], tm["tick_lateness_ms"]
    # a latency sample for every tick whose command came, in time or late
    assert 0.9 * ticks <= lat["n"] <= ticks
    assert tm["ticks"] == ticks
    assert 0 < lat["p50_ms"] <= lat["p99_ms"] <= lat["max_ms"]
    assert lat["p50_ms"] < 2.0                       # typically within one control period
    # every tick without a command is a missed deadline, and so is every late one; never more than the ticks
    assert ticks - lat["n"] <= tm["deadline_misses"] <= ticks
    assert late["n"] == ticks and late["p50_ms"] <= late["p99_ms"] <= late["max_ms"]
    nodes = set(tm["compute_per_tick_ms"])
    assert {"plant", "ekf", "moment_estimator", "gcnet_controller", "recorder"} <= nodes
    assert all(c["n"] > 0.9 * ticks for n, c in tm["compute_per_tick_ms"].items() if n != "recorder")
