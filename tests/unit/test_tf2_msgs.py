"""tf2_msgs/msg/TFMessage, built from interfaces/tf2_msgs into the venv (tf2_msgs is not on PyPI):
it imports, its CDR is what a ROS 2 Jazzy reader expects (rosbags' Jazzy type store), its RIHS01
type hash is upstream's, and two rclpy nodes exchange it over the real middleware."""
import json
import sys
import time
from pathlib import Path

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Quaternion, Transform, TransformStamped, Vector3
from std_msgs.msg import Header
from tf2_msgs.msg import TFMessage

TYPE = "tf2_msgs/msg/TFMessage"


@pytest.fixture(scope="module")
def jazzy():
    return get_typestore(Stores.ROS2_JAZZY)


def _tf(frames=(("world", "base_link"), ("base_link", "imu"))) -> TFMessage:
    return TFMessage(transforms=[
        TransformStamped(header=Header(stamp=Time(sec=12 + k, nanosec=345_000_000 + k), frame_id=parent),
                         child_frame_id=child,
                         transform=Transform(translation=Vector3(x=1.5 + k, y=-2.25, z=0.125 * k),
                                             rotation=Quaternion(x=0.0, y=0.6, z=0.0, w=0.8)))
        for k, (parent, child) in enumerate(frames)])


def _plain(t: TransformStamped) -> tuple:
    tr, q = t.transform.translation, t.transform.rotation
    return (t.header.stamp.sec, t.header.stamp.nanosec, t.header.frame_id, t.child_frame_id,
            tr.x, tr.y, tr.z, q.x, q.y, q.z, q.w)


def test_rclpy_cdr_reads_back_in_the_jazzy_type_store_and_the_other_way(jazzy):
    msg = _tf()
    raw = serialize_message(msg)
    theirs = jazzy.deserialize_cdr(raw, TYPE)
    assert [_plain(t) for t in theirs.transforms] == [_plain(t) for t in msg.transforms]
    # and back: rosbags' CDR of the same values reads as the same message in rclpy (not compared
    # byte for byte: Fast CDR leaves its alignment padding as it finds it, rosbags writes zeros)
    assert len(jazzy.serialize_cdr(theirs, TYPE)) == len(raw)
    assert deserialize_message(bytes(jazzy.serialize_cdr(theirs, TYPE)), TFMessage) == msg
    assert deserialize_message(raw, TFMessage) == msg
    assert deserialize_message(serialize_message(TFMessage()), TFMessage).transforms == []


def test_the_type_hash_is_upstreams(jazzy):
    """The hash rosidl generated (share/tf2_msgs/msg/TFMessage.json) is the one rosbags computes from
    the Jazzy definitions; the graph test below checks that the middleware advertises the same."""
    description = json.loads((Path(sys.prefix) / "share/tf2_msgs/msg/TFMessage.json").read_text())
    hashes = {h["type_name"]: h["hash_string"] for h in description["type_hashes"]}
    assert hashes[TYPE] == jazzy.hash_rihs01(TYPE)
    for nested in ("geometry_msgs/msg/TransformStamped", "std_msgs/msg/Header", "builtin_interfaces/msg/Time"):
        assert hashes[nested] == jazzy.hash_rihs01(nested)


def _spin_until(executor, done, what: str, timeout: float = 15.0) -> None:
    deadline = time.monotonic() + timeout
    while not done():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        executor.spin_once(timeout_sec=0.01)


@pytest.mark.timeout(120)
def test_two_nodes_exchange_tf_over_fast_dds(ros_domain, monkeypatch, jazzy):
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    try:
        assert rclpy.get_rmw_implementation_identifier() == "rmw_fastrtps_cpp"
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        got: list[TFMessage] = []
        raw: list[bytes] = []
        sub_node = Node("tf2_msgs_sub", context=ctx)
        sub_node.create_subscription(TFMessage, "/tf_test", got.append, qos)
        sub_node.create_subscription(TFMessage, "/tf_test", raw.append, qos, raw=True)
        pub_node = Node("tf2_msgs_pub", context=ctx)
        pub = pub_node.create_publisher(TFMessage, "/tf_test", qos)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(sub_node)
        ex.add_node(pub_node)
        _spin_until(ex, lambda: pub.get_subscription_count() >= 2 and sub_node.count_publishers("/tf_test") >= 1,
                    "the subscriptions to match")

        # what the middleware advertises for the type (rosidl's C type support) is upstream's hash
        info = sub_node.get_publishers_info_by_topic("/tf_test")
        assert [i.topic_type for i in info] == [TYPE]
        assert str(info[0].topic_type_hash) == jazzy.hash_rihs01(TYPE)

        sent = [_tf(), _tf((("map", "odom"),)), TFMessage()]
        for msg in sent:
            pub.publish(msg)
        _spin_until(ex, lambda: len(got) >= len(sent) and len(raw) >= len(sent), "the messages")
        assert got == sent
        assert [[_plain(t) for t in jazzy.deserialize_cdr(b, TYPE).transforms] for b in raw] == \
               [[_plain(t) for t in m.transforms] for m in sent]
        ex.shutdown()
        sub_node.destroy_node()
        pub_node.destroy_node()
    finally:
        rclpy.try_shutdown(context=ctx)
