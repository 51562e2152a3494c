"""The fault matrix: graph flights with faults flown on purpose, judged from their bags.

Each fault of quad_model.faults is flown at least once: the failsafe (or the plant's own, when
the controller is the one gone) must fire within one control period of the fault, the flight end
or recover as its policy says, the bag be readable to the end with the fault recorded, and
nothing published before the fault be missing from it.
"""
import numpy as np
import pytest

from flight_analysis.bag_reader import read_flight
from flight_bringup.launcher import LaunchError, run_scenario
from flight_bringup.scenario import load_scenario

PERIOD = 0.002
TARGET = np.array([0.0, 0.0, -1.5])


def hover(duration: float, **extra):
    return load_scenario("hover_point", {"duration": duration, **extra})


def _contiguous(t: np.ndarray, until: float) -> bool:
    """Every tick from the first stamp up to ``until`` is present exactly once."""
    t = t[t < until - 1e-9]
    return len(t) > 0 and np.allclose(np.diff(t), PERIOD, atol=1e-6)


def _faults(run) -> dict[int, dict]:
    return {f["index"]: f for f in run.summary["faults"]["faults"]}


@pytest.fixture(scope="module")
def baseline(tmp_path_factory):
    """The fault-free flight the lockstep comparisons are made against."""
    return run_scenario(hover(2.5), tmp_path_factory.mktemp("bags"), "baseline", progress=False)


def test_topic_faults_fail_safe_at_their_tick_and_recover(tmp_path):
    """Drop and corrupt (NaN, short, past and future stamps) at the publishing node: the controller
    answers the faulted tick itself with the failsafe, and flies on after the window."""
    faults = [{"kind": "drop", "topic": "state/odom", "at": 0.6, "duration": 0.1},
              {"kind": "corrupt", "topic": "state/odom", "at": 1.0, "duration": 0.01, "how": "nan"},
              {"kind": "corrupt", "topic": "rotor_speeds", "at": 1.4, "duration": 0.004, "how": "short"},
              {"kind": "corrupt", "topic": "state/odom", "at": 1.8, "duration": 0.004, "how": "future"},
              {"kind": "corrupt", "topic": "state/odom", "at": 2.2, "duration": 0.004, "how": "past"}]
    run = run_scenario(hover(2.6, faults=faults), tmp_path, "topic_faults", progress=False)
    s = run.summary
    assert s["end"] == "duration" and not s["crashed"] and s["cmd_timeouts"] == 0
    for i, spec in enumerate(faults):
        f = _faults(run)[i]
        assert f["failsafe_after_periods"] is not None and f["failsafe_after_periods"] <= 1, f
        end = spec["at"] + spec["duration"]
        assert f["recovered_t"] is not None and f["recovered_t"] <= end + 3 * PERIOD, f
    assert np.linalg.norm(np.array(s["final_position"]) - TARGET) < 0.1
    fl = read_flight(run.bag)
    assert sum(e.get("event") == "fault" for e in fl.events) == len(faults)
    assert _contiguous(fl.imu.t, 2.6) and _contiguous(fl.truth.t, 2.6)    # the plant's streams: whole
    assert _contiguous(fl.state.t, 0.6)                                   # the estimate up to the drop


def test_a_rogue_commander_and_a_starved_estimator_change_nothing_in_lockstep(baseline, tmp_path):
    """Full-throttle rotor_cmd from another node for 1 s, and the EKF given 30% of the CPU for
    1 s: the plant refuses and counts every rogue command, and the flight is the fault-free one,
    stamp for stamp and bit for bit (the starved EKF is only slower)."""
    faults = [{"kind": "rogue", "at": 0.5, "duration": 1.0},
              {"kind": "starve", "node": "ekf", "at": 0.8, "duration": 1.0, "share": 0.3}]
    run = run_scenario(hover(2.5, faults=faults), tmp_path, "rogue", progress=False)
    s = run.summary
    rogue = next(f for f in s["faults"]["faults"] if f["fault"] == "rogue")
    assert rogue["sent"] == round(1.0 / PERIOD)                     # one command per tick of its window
    assert s["faults"]["refused_cmds"]["foreign"] >= rogue["sent"]   # every one refused (and counted)
    assert s["failsafes"] == 0 and s["cmd_timeouts"] == 0
    assert "ekf" in s["processes"]                                        # the starved node ran apart
    a, b = read_flight(baseline.bag), read_flight(run.bag)
    for attr in ("truth", "state", "cmd"):
        sa, sb = getattr(a, attr), getattr(b, attr)
        assert np.array_equal(sa.t, sb.t) and np.array_equal(sa.v, sb.v), attr


def test_a_killed_estimator_fails_safe_and_is_respawned(tmp_path):
    """SIGKILL to the EKF at 1.0 s, policy respawn: failsafe at the killed tick, the lockstep plant
    waits for the new EKF, which initialises from the next pose, and control resumes."""
    run = run_scenario(hover(2.5, faults=[{"kind": "kill", "node": "ekf", "at": 1.0}], on_death={"ekf": "respawn"}),
                       tmp_path, "kill_ekf", progress=False)
    s = run.summary
    f = _faults(run)[0]
    # the plant waits for the respawn from node_died on, which the launcher's loop publishes when it
    # sees the death: under a loaded machine the failsafe flies up to ~0.6 s of sim time before that
    assert f["failsafe_after_periods"] <= 1 and f["recovered_t"] is not None and f["recovered_t"] < 2.0
    assert s["faults"]["node_deaths"][0]["node"] == "ekf" and s["faults"]["node_deaths"][0]["exit_code"] == -9
    assert s["faults"]["respawns"][0]["node"] == "ekf"
    assert s["end"] == "duration" and not s["crashed"]
    assert np.linalg.norm(np.array(s["final_position"]) - TARGET) < 0.1
    fl = read_flight(run.bag)
    assert _contiguous(fl.state.t, 1.0) and fl.state.t[-1] > 2.4       # before the kill whole; after, back


def test_frozen_nodes_of_the_dfbc_graph(tmp_path):
    """The DFBC graph: the EKF frozen for 0.1 s (the DFBC fails safe at once and resumes), then the
    controller frozen for 0.1 s (the plant's own failsafe: hover trim from the next tick, paced
    to the wall clock, until commands come back). How long the vehicle flies on hover trim is
    wall-clock time: the freeze, plus however long the thawed controller takes to catch up (0.1 s
    idle, 0.44 s once beside the parallel suite). On the track at alpha 1 the DFBC could not catch
    the vehicle after 0.3 s of it; at alpha 0.6 (a slower lap) it caught it after 0.5 s."""
    faults = [{"kind": "freeze", "node": "ekf", "at": 1.0, "duration": 0.1},
              {"kind": "freeze", "node": "dfbc_indi", "at": 1.6, "duration": 0.1}]
    slower = {"type": "dfbc", "laps_flown": 4, "params": {"alpha": 0.6}}
    run = run_scenario(load_scenario("track_dfbc", {"duration": 2.4, "faults": faults, "controller": slower}),
                       tmp_path, "freeze", progress=False)
    s = run.summary
    f0, f1 = _faults(run)[0], _faults(run)[1]
    # the thawed EKF works through its backlog while the plant flies on (lockstep with the DFBC's
    # failsafe answers): how many ticks that takes depends on the machine's load (1.108 s idle,
    # 1.198 s beside a parallel test run)
    assert f0["failsafe_after_periods"] <= 1 and f0["recovered_t"] <= 1.1 + 0.2
    assert f1["failsafe_after_periods"] <= 1 and f1["recovered_t"] is not None
    assert s["faults"]["commander_lost"] >= 1
    assert s["end"] == "duration" and not s["crashed"]


def test_a_node_death_ends_the_run_by_default_with_the_bag_kept(tmp_path):
    with pytest.raises(LaunchError, match=r"node .ekf. died \(exit code 0\)"):
        run_scenario(hover(2.0, faults=[{"kind": "kill", "node": "ekf", "at": 0.5, "signal": "SIGTERM"}]),
                     tmp_path, "kill_end", progress=False)
    fl = read_flight(tmp_path / "kill_end")
    kinds = [e.get("event") for e in fl.events]
    assert "fault" in kinds and "node_died" in kinds
    assert _contiguous(fl.state.t, 0.5)
