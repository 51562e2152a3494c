"""The pure parts of fault handling: scenario entries, topic faults at the source, the stamp join's
watchdog target, signed commands, the fault summary read from events, and which process exits
count as deaths."""
import math

import numpy as np
import pytest
from nav_msgs.msg import Odometry

from flight_analysis.fault_summary import fault_summary
from flight_bringup.scenario import ScenarioError, load_scenario
from quad_model.faults import TopicFaults, corrupt, decode, encode, parse_faults, process_actions
from flight_ros.join import StampJoin
from flight_ros.messages import rotor_msg, stamp_ns
from quad_model import guard


@pytest.mark.parametrize("faults, where", [
    ([{"kind": "explode", "at": 1.0}], "faults[0].kind"),
    ([{"kind": "kill", "node": "plant", "at": 1.0}], "faults[0].node"),
    ([{"kind": "kill", "node": "ekf", "at": 99.0}], "faults[0].at"),
    ([{"kind": "freeze", "node": "ekf", "at": 1.0}], "faults[0].duration"),
    ([{"kind": "kill", "node": "ekf", "at": 1.0, "signal": "SIGHUP"}], "faults[0].signal"),
    ([{"kind": "drop", "topic": "nope", "at": 1.0, "duration": 0.1}], "faults[0].topic"),
    ([{"kind": "corrupt", "topic": "state/odom", "at": 1.0, "duration": 0.1, "how": "short"}], "faults[0].how"),
    ([{"kind": "starve", "node": "ekf", "at": 1.0, "duration": 1.0, "share": 1.5}], "faults[0].share"),
    ([{"kind": "drop", "topic": "imu", "at": 1.0, "duration": 0.1, "color": "red"}], "faults[0]: unknown key"),
    ([{"kind": "rogue", "at": 1.0, "duration": 0.5, "signed": "yes"}], "faults[0].signed"),
    ({"kind": "kill"}, "faults: input should be a valid list"),
])
def test_a_bad_fault_entry_is_one_line_naming_file_and_key(faults, where):
    with pytest.raises(ScenarioError) as err:
        load_scenario("hover_point", {"faults": faults})
    text = str(err.value)
    assert "\n" not in text and "hover_point.yaml" in text and where in text


def test_a_signed_rogue_is_named_so_and_its_field_survives_the_fault_event():
    (plain,), (signed,) = (parse_faults([{"kind": "rogue", "at": 1.0, "duration": 0.5, **extra}], 3.0, ["plant"], {})
                           for extra in ({}, {"signed": True}))
    assert plain.label() == "rogue rotor_cmd" and signed.label() == "rogue rotor_cmd (signed)"
    assert plain.to_dict()["signed"] is False and signed.to_dict()["signed"] is True
    assert type(signed).from_event({**signed.event_fields(), "by": "rogue_commander"}).label() == signed.label()


def test_a_bad_death_policy_names_the_node():
    with pytest.raises(ScenarioError, match=r"on_death\.ekf: must be one of"):
        load_scenario("hover_point", {"on_death": {"ekf": "pray"}})
    with pytest.raises(ScenarioError, match=r"on_death\.moment_estimator: not a node of this graph"):
        load_scenario("hover_point", {"on_death": {"moment_estimator": "respawn"}})


def test_faults_become_node_parameters_and_processes():
    s = load_scenario("hover_point", {"faults": [
        {"kind": "freeze", "node": "gcnet_controller", "at": 0.5, "duration": 0.3},
        {"kind": "corrupt", "topic": "rotor_speeds", "at": 1.0, "duration": 0.01, "how": "short"},
        {"kind": "kill", "node": "ekf", "at": 2.0}], "on_death": {"ekf": "respawn"}})
    p = s.node_parameters()
    assert p["plant"]["hold_at"] == [0.5, 0.8, 2.0]          # freeze start, its end, the kill
    assert [f.topic for f in decode(p["plant"]["faults"])] == ["rotor_speeds"]
    assert "faults" not in p["ekf"]
    assert sorted(s.isolated) == ["ekf", "gcnet_controller"]
    assert [a for _, _, a in process_actions(s.faults)] == ["stop", "cont", "kill"]
    from flight_bringup.launcher import processes
    procs = processes(s, "all")
    assert procs["ekf"] == ["ekf"] and procs["gcnet_controller"] == ["gcnet_controller"]
    assert "ekf" not in procs["container"] and "recorder" in procs["container"]


def test_topic_faults_hit_their_window_by_stamp_and_leave_the_original_alone():
    faults = parse_faults([{"kind": "drop", "topic": "rotor_speeds", "at": 1.0, "duration": 0.004},
                           {"kind": "corrupt", "topic": "rotor_speeds", "at": 2.0, "duration": 0.002, "how": "short"},
                           {"kind": "corrupt", "topic": "rotor_speeds", "at": 3.0, "duration": 0.002, "how": "future"}],
                          10.0, ["plant"], {"rotor_speeds": "plant"})
    tf = TopicFaults(decode(encode(faults)))
    m = rotor_msg(0, np.full(4, 7000.0))
    for ns, kept in ((998_000_000, True), (1_000_000_000, False), (1_002_000_000, False), (1_004_000_000, True)):
        assert (tf.apply(m, ns) is not None) == kept
    short = tf.apply(m, 2_000_000_000)
    assert len(short.velocity) == 3 and len(m.velocity) == 4
    m.header.stamp.sec = 3
    future = tf.apply(m, 3_000_000_000)
    assert stamp_ns(future.header.stamp) == 3_500_000_000 and stamp_ns(m.header.stamp) == 3_000_000_000


def test_nan_corruption_reaches_every_value_of_an_odometry():
    m = Odometry()
    bad = corrupt(m, "nan")
    p, q, v = bad.pose.pose.position, bad.pose.pose.orientation, bad.twist.twist.linear
    assert all(math.isnan(x) for x in (p.x, p.y, p.z, q.x, v.x, bad.twist.twist.angular.z))
    assert m.pose.pose.position.x == 0.0


def test_the_watchdog_answers_the_oldest_tick_not_a_future_stamp():
    j = StampJoin(("state", "rotors"))
    j.add(2_500_000_000, "rotors", 1)
    j.add(3_000_000_000, "state", 1)         # a corrupted, future-stamped state
    assert j.oldest() == 2_500_000_000 and j.missing(2_500_000_000) == ["state"]
    j.done(2_500_000_000)
    assert j.add(2_502_000_000, "rotors", 1)  # the ticks it skipped are still answered


def test_signed_commands_verify_and_forgeries_do_not():
    key = bytes.fromhex(guard.new_key())
    m = rotor_msg(1_000_000, np.full(4, 7000.0))
    tag = guard.tag(key, 1_000_000, m.velocity, m.name)
    assert guard.verify(key, 1_000_000, m.velocity, tag, m.name)
    assert not guard.verify(key, 3_000_000, m.velocity, tag, m.name)                    # replayed at another tick
    assert not guard.verify(key, 1_000_000, [v + 1 for v in m.velocity], tag, m.name)  # other speeds
    assert not guard.verify(bytes(16), 1_000_000, m.velocity, tag, m.name)             # another key
    assert not guard.verify(key, 1_000_000, m.velocity, "", m.name)
    permuted = [m.name[1], m.name[0], *m.name[2:]]                                     # the same speeds on other rotors
    assert not guard.verify(key, 1_000_000, m.velocity, tag, permuted)


def test_fault_summary_attributes_each_failsafe_to_the_latest_fault():
    ev = [{"event": "start", "t": 0.0},
          {"event": "fault", "t": 1.0, "index": 0, "fault": "drop", "topic": "state/odom", "at": 1.0, "duration": 0.1},
          {"event": "failsafe", "t": 1.0}, {"event": "failsafe_cleared", "t": 1.102},
          {"event": "fault", "t": 1.05, "index": 1, "fault": "rogue", "at": 1.05, "duration": 1.0},
          {"event": "fault", "t": 3.0, "index": 2, "fault": "kill", "node": "ekf", "at": 3.0, "signal": "SIGKILL"},
          {"event": "failsafe", "t": 3.002},
          {"event": "end", "t": 4.0, "foreign_cmds": 500, "out_of_tick_cmds": 0, "rejected_cmds": 0}]
    s = fault_summary(ev, 0.002)
    f0, f1, f2 = s["faults"]
    assert (f0["failsafe_after_periods"], f0["recovered_t"]) == (0, 1.102)
    assert f1["first_failsafe_t"] is None and f1["label"] == "rogue rotor_cmd"
    assert f2["failsafe_after_periods"] == 1 and f2["recovered_t"] is None and f2["label"] == "kill ekf (SIGKILL)"
    assert s["refused_cmds"]["foreign"] == 500
    assert fault_summary([{"event": "start", "t": 0.0}]) is None


class _FakeNode:
    """What a FaultRunner asks of the launcher's node: publishers that swallow, subscriptions."""

    def create_publisher(self, *_args, **_kwargs):
        return type("Pub", (), {"publish": lambda self, msg: None})()

    def create_subscription(self, *_args, **_kwargs):
        return None


class _RecorderDoneGraph:
    """A launcher graph whose recorder process has exited 0 (it finished its bag)."""

    procs: dict = {}
    logs = {"recorder": None}

    def dead(self, except_=()):
        return [("recorder", 0)]

    def tail(self, _proc):
        return ""


def test_a_recorder_done_before_the_plant_has_exited_is_not_a_death():
    """The recorder finishes on the plant's end event and can be done before the plant's process
    is: that exit is no death; an exit 0 without an end event becomes one after the grace."""
    import json
    import time

    from std_msgs.msg import String

    from flight_bringup.fault_runner import FINISH_GRACE, FaultRunner, NodeDied

    s = load_scenario("hover_point")
    proc_of = {"plant": "plant", "recorder": "recorder"}
    runner = FaultRunner(_FakeNode(), _RecorderDoneGraph(), s, proc_of, None, set())
    runner.check_deaths(ignore=("plant",))   # within the grace: the end event may still be on its way
    runner._on_event(String(data=json.dumps({"event": "end", "t": 1.0, "reason": "duration"})))
    runner.check_deaths(ignore=("plant",))
    assert "recorder" in runner.gone
    early = FaultRunner(_FakeNode(), _RecorderDoneGraph(), s, proc_of, None, set())
    early.check_deaths(ignore=("plant",))
    early._exited_at["recorder"] = time.monotonic() - FINISH_GRACE - 0.1
    with pytest.raises(NodeDied, match="recorder"):
        early.check_deaths(ignore=("plant",))


def test_signed_events_pass_their_gate_once_and_forgeries_do_not():
    import json

    key = bytes.fromhex(guard.new_key())
    body = json.dumps({"event": "end", "t": 2.0, "reason": "duration", "src": "plant", "session": "ab", "seq": 1})
    data = guard.sign_event(key, body)
    later = guard.sign_event(key, body.replace('"seq": 1', '"seq": 2'))
    gate = guard.EventGate(key)
    assert gate.check(data) is None and json.loads(data)["reason"] == "duration"   # still plain JSON
    assert gate.check(data) == "replay"                                             # the same again
    assert gate.check(later) is None
    assert gate.check(data) == "replay"                                             # an older one after it
    assert gate.check(body) == "unsigned"
    assert gate.check(data.replace("duration", "crash")) == "bad tag"               # any change to the text
    assert guard.EventGate(bytes(16)).check(data) == "bad tag"                      # another run's key
    assert gate.refused == {"replay": 2, "unsigned": 1, "bad tag": 1}
    assert guard.EventGate(b"").check(body) is None                                 # no key: a hand-started graph
