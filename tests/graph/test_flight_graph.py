"""Flights of the real ROS 2 graph (rclpy nodes in the default arrangement: one container with
intra-process delivery; DDS to the launcher), judged from their bags."""
import numpy as np
import pytest

from flight_analysis.bag_reader import read_flight
from flight_bringup.launcher import run_scenario
from flight_bringup.scenario import load_scenario
from gcnet_controller.models import model_path
from gcnet_controller.policy import GcnetPolicy
from quad_model import BatchSimulator, CrashRules, hover_command, hover_state, load_params

from gcnet_controller.models import MODEL_DIR

def require_model(name: str) -> None:
    if not (MODEL_DIR / f"{name}.onnx").is_file():
        pytest.fail(f"shipped model {name}.onnx is missing from {MODEL_DIR}")


PERFECT = {"sensors": {"accel_noise": 0.0, "gyro_noise": 0.0, "rotor_noise": 0.0, "accel_bias": [0, 0, 0],
                       "gyro_bias": [0, 0, 0]},
           "mocap": {"latency": 0.0, "position_noise": 0.0, "attitude_noise_deg": 0.0}}


@pytest.fixture(scope="module")
def hover_flight(tmp_path_factory):
    """One 3 s hover flight at the default noise, shared by the checks that only read its bag."""
    require_model("hover_nominal")
    out = tmp_path_factory.mktemp("bags")
    return run_scenario(load_scenario("hover_point", {"duration": 3.0}), out, "hover", progress=False)


def test_topics_arrive_at_their_rates_with_frames(hover_flight):
    f = read_flight(hover_flight.bag)
    s = hover_flight.summary
    assert s["end"] == "duration" and not s["crashed"]
    assert s["cmd_timeouts"] == 0
    ticks = f.event("end")["ticks"]
    assert ticks == 1500
    assert len(f.imu) >= ticks and len(f.rotors) >= ticks and len(f.truth) >= ticks
    assert np.allclose(np.diff(f.imu.t), 0.002)                    # 500 Hz, no gap
    rate = (len(f.state) - 1) / (f.state.t[-1] - f.state.t[0])
    assert rate == pytest.approx(500.0, rel=0.01)                  # estimate at every tick
    pose_rate = f.counts["/optitrack/pose"] / 3.0
    assert 110 < pose_rate < 125
    assert len(f.cmd) >= ticks - 60                                # commands from the first estimate on
    assert np.all(np.isfinite(f.state.v))
    e = s["estimator"]
    assert e["position_rmse_m"] < 0.01 and e["attitude_rmse_deg"] < 1.0


def test_lockstep_streams_do_not_depend_on_the_process_arrangement(tmp_path):
    """Lockstep is reproducible whatever the processes: the adaptive graph (every node, default
    noise) flown in one container, as the tick chain's container and a recorder apart, and as one
    process per node gives identical ground
    truth, state/odom, moment_ext and rotor_cmd streams, stamp for stamp and bit for bit."""
    s = load_scenario("hover_square_adaptive_roll", {"duration": 1.5})
    runs = {c: run_scenario(s, tmp_path, c, progress=False, compose=c) for c in ("all", "chain", "separate")}
    assert runs["all"].summary["processes"] == {"container": [*s.nodes, "recorder"]}
    assert len(runs["separate"].summary["processes"]) == len(s.nodes) + 1
    f = {c: read_flight(r.bag) for c, r in runs.items()}
    for c, r in runs.items():
        assert r.summary["cmd_timeouts"] == 0 and not r.summary["crashed"] and r.summary["failsafes"] == 0, c
        # the events of every node reach the recorder, whichever process it is in
        timing = {e["node"] for e in f[c].events if e.get("event") == "timing"}
        assert f[c].event("start") and f[c].event("end") and timing == {*s.nodes, "recorder"} - {"plant"}, c
    for other in ("chain", "separate"):
        for stream in ("truth", "state", "moment_ext", "cmd"):
            a, b = getattr(f["all"], stream), getattr(f[other], stream)
            assert len(a) == len(b) > 600, (other, stream)
            np.testing.assert_array_equal(a.t, b.t)
            np.testing.assert_array_equal(a.v, b.v)



def test_the_mock_optitrack_node_flies_the_mocap_when_it_is_not_inline(tmp_path):
    """``mocap: {inline: false}``: a mock_optitrack node of its own (the wiring brings it for the
    EKF's optitrack/pose) turns ground truth into poses at the capture rate; the flight holds the
    point through it. (Its params file once held YAML aliases, the plant's and its shared mocap
    values, which rcl refuses: no flight started.)"""
    s = load_scenario("hover_point", {"duration": 2.0, "mocap": {"inline": False}})
    assert "mock_optitrack" in s.nodes and s.publishers()["optitrack/pose"] == "mock_optitrack"
    run = run_scenario(s, tmp_path, "mock", progress=False)
    r = run.summary
    assert r["end"] == "duration" and not r["crashed"] and r["failsafes"] == 0, r
    f = read_flight(run.bag)
    assert f.counts.get("/optitrack/pose", 0) >= 2.0 * 120 * 0.9   # 120 Hz capture (defaults.yaml)
    assert np.linalg.norm(f.state.v[-1, 0:3] - f.truth.v[-1, 0:3]) < 0.02   # the EKF fused its poses


def test_compiled_kernels_fly_the_flight_of_their_python_twins(tmp_path, monkeypatch):
    """The plant's RK4, the EKF's prediction, pose update and outputs and the moment estimator's
    sample run compiled by default; with FLIGHT_COMPILED=0 every node runs their Python twins.
    Both give the same ground truth, state/odom, moment_ext and rotor_cmd streams, bit for bit."""
    s = load_scenario("hover_square_adaptive_roll", {"duration": 1.0})
    compiled = run_scenario(s, tmp_path, "compiled", progress=False)
    monkeypatch.setenv("FLIGHT_COMPILED", "0")
    python = run_scenario(s, tmp_path, "python", progress=False)
    logs = (tmp_path / "python.run" / "container.log").read_text()
    assert "dynamics Python (FLIGHT_COMPILED=0)" in logs and "pose update floats (not compiled)" in logs
    assert "each sample Python (not compiled)" in logs
    a, b = read_flight(compiled.bag), read_flight(python.bag)
    for stream in ("truth", "state", "moment_ext", "cmd"):
        x, y = getattr(a, stream), getattr(b, stream)
        assert len(x) == len(y) > 400, stream
        np.testing.assert_array_equal(x.t, y.t)
        np.testing.assert_array_equal(x.v, y.v)


def test_graph_flight_equals_batch_simulation(tmp_path):
    """Perfect sensing, no disturbance: the graph and the batch simulator fly the same path."""
    require_model("hover_nominal")
    start = [0.8, -0.6, -1.2]
    s = load_scenario("hover_point", {**PERFECT, "duration": 3.0, "start": {"position": start}})
    res = run_scenario(s, tmp_path, "g", progress=False)
    f = read_flight(res.bag)
    p = load_params()
    lim = p.limits("hover")
    pol = GcnetPolicy.load(model_path("hover_nominal"))
    target = np.array([0.0, 0.0, -1.5])
    u_trim = np.full((1, 4), hover_command(p, lim))

    def policy(t, x):
        if t < 0.02 - 1e-9:  # the EKF's first estimate comes with the first pose + mocap_apply_delay
            return u_trim
        xi = x.copy()
        xi[:, 0:3] -= target
        return pol(xi)

    sim = BatchSimulator(p, lim, dt=1e-3, crash_rules=CrashRules())
    batch = sim.run(hover_state(p, start)[None], policy, 3.0, control_period=2e-3, record_every=2)
    n = min(len(f.truth), len(batch.t))
    err = np.linalg.norm(f.truth.v[:n, 0:3] - batch.x[:n, 0, 0:3], axis=1)
    assert err.max() < 0.01, f"graph and batch simulator differ by {err.max():.4f} m"
    # a real flight, not a vehicle sitting still: it covered most of the 1.1 m to the target
    assert np.linalg.norm(f.truth.v[-1, 0:3] - np.array(start)) > 0.7


@pytest.fixture(scope="module")
def adaptive_square(tmp_path_factory):
    """The adaptive hover network on the 3 x 4 m rectangle under a 0.03 N m roll moment: one lap,
    every side of it (20 s: five targets, the last the first corner again)."""
    require_model("hover_adaptive")
    out = tmp_path_factory.mktemp("square")
    return run_scenario(load_scenario("hover_square_adaptive_roll", {"duration": 20.0}), out, "square",
                        progress=False)


def test_adaptive_hover_flies_the_rectangle_under_a_roll_moment(adaptive_square):
    from flight_analysis.metrics import hover_legs
    from flight_analysis.summary import normalized_commands

    f = read_flight(adaptive_square.bag)
    assert not adaptive_square.summary["crashed"]
    switches = [(e["t"], np.array(e["position"])) for e in f.events if e.get("event") == "target"]
    assert len(switches) == 5   # 4 corners and back to the first
    legs = hover_legs(f.truth.t, f.truth.v[:, 0:3], f.cmd.t, normalized_commands(f), switches, radius=0.1)
    assert len(legs) == 4 and all(np.isfinite(g.arrival) for g in legs), [g.arrival for g in legs]
    assert all(g.final_error < 0.1 for g in legs)


def test_ekf_accuracy_in_a_hover_square_flight(adaptive_square):
    e = adaptive_square.summary["estimator"]
    assert e["position_rmse_m"] <= 0.01
    assert e["velocity_rmse_m_s"] <= 0.05
    assert e["attitude_rmse_deg"] <= 1.0


def test_moment_estimator_converges_to_the_injected_moment(adaptive_square):
    f = read_flight(adaptive_square.bag)
    t0 = f.moment_ext.t[0]
    settled = (f.moment_ext.t > t0 + 1.0) & (f.moment_ext.t < t0 + 3.5)   # hovering at the first target
    mx = f.moment_ext.v[settled, 0]
    assert abs(np.median(mx) - 0.03) <= max(0.003, 0.002)


def test_waypoint_network_flies_the_track_through_the_graph(tmp_path):
    """The adaptive waypoint network through the 4 x 3 m track (gates switched within 1.2 m),
    EKF and moment estimator in the loop, default noise: no crash and a lap in about 4 s, as in
    the experiments (4 laps in ~16 s)."""
    require_model("waypoint_adaptive")
    res = run_scenario(load_scenario("track_gcnet", {"duration": 6.0}), tmp_path, "track", progress=False)
    assert not res.summary["crashed"]
    f = read_flight(res.bag)
    switches = [e["t"] for e in f.events if e.get("event") == "target"]
    # the first target is announced at the start; every later one is a gate reached
    assert len(switches) >= 6, switches
    assert switches[5] - switches[1] < 5.0, f"one lap took {switches[5] - switches[1]:.2f} s"
