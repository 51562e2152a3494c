"""The graph is read from the nodes' declarations (flight_bringup.wiring): the nodes a controller's
reads bring in, who publishes and who reads each stream, what is recorded and whose signatures
count; a stream nobody publishes is refused in one line."""
import pytest

from flight_bringup import wiring
from flight_bringup.scenario import load_scenario
from quad_model import topics


class _Declared:
    def __init__(self, pub, sub, types=None):
        self.PUBLISHES, self.SUBSCRIBES, self.TYPES, self.EXECUTABLE = tuple(pub), tuple(sub), types or {}, None

    def streams(self, params):
        return self.PUBLISHES, self.SUBSCRIBES


def _with(monkeypatch, **fakes):
    real = wiring.node_class
    monkeypatch.setattr(wiring, "node_class", lambda n: fakes[n] if n in fakes else real(n))


def test_a_controller_reading_imu_only_flies_without_estimators(monkeypatch):
    _with(monkeypatch, imu_ctrl=_Declared([topics.ROTOR_CMD, "imu_ctrl/debug"], [topics.IMU],
                                          {"imu_ctrl/debug": "std_msgs/msg/String"}))
    w = wiring.graph_wiring("imu_ctrl", {"plant": {"mocap_inline": True}})
    assert w.nodes == ("plant", "imu_ctrl")
    assert w.consumers()[topics.IMU] == ("plant", ["imu_ctrl"]) and w.streams()[topics.ROTOR_CMD] == "imu_ctrl"
    assert "imu_ctrl/debug" in w.recorded() and w.senders()["imu_ctrl/debug"] == "imu_ctrl"


def test_reading_moment_ext_brings_the_moment_estimator_and_its_inputs(monkeypatch):
    _with(monkeypatch, m_ctrl=_Declared([topics.ROTOR_CMD], [topics.MOMENT_EXT]))
    w = wiring.graph_wiring("m_ctrl", {"plant": {"mocap_inline": False}})
    # the moment estimator reads state/odom (the EKF), which reads the mocap (mock_optitrack here)
    assert w.nodes == ("plant", "mock_optitrack", "ekf", "moment_estimator", "m_ctrl")
    assert w.streams()[topics.MOCAP_POSE] == "mock_optitrack" and w.senders()[topics.TF] == "plant+ekf"


def test_a_stream_nobody_publishes_is_refused(monkeypatch):
    _with(monkeypatch, lost=_Declared([topics.ROTOR_CMD], [topics.STATE, "wind/odom"]),
          wind=_Declared([topics.ROTOR_CMD], [topics.GROUND_TRUTH, topics.ROTOR_CMD]))
    assert wiring.graph_wiring("lost", {}).nodes == ("plant", "ekf", "lost")   # wind/odom is no stream
    monkeypatch.setattr(topics, "STREAMS", (*topics.STREAMS, "wind/odom"))
    with pytest.raises(wiring.WiringError, match="lost reads wind/odom, which no node of the graph publishes"):
        wiring.graph_wiring("lost", {})


def test_the_shipped_graphs_as_their_nodes_declare_them():
    s = load_scenario("hover_square_adaptive_roll")
    assert s.nodes == ["plant", "ekf", "moment_estimator", "gcnet_controller"] and s.adaptive
    assert load_scenario("hover_point").nodes == ["plant", "ekf", "gcnet_controller"]
    d = load_scenario("track_dfbc", {"mocap": {"inline": False}})
    assert d.nodes == ["plant", "mock_optitrack", "ekf", "dfbc_indi"]
    assert d.wiring.consumers()[topics.IMU] == ("plant", ["ekf", "dfbc_indi"])
    assert topics.REFERENCE in d.wiring.recorded() and topics.TARGET not in d.wiring.recorded()
