"""flight_ros.cdr encodes the stream types exactly as rclpy does: rclpy and rosbags decode its bytes
to the message that went in, whatever the frame names, lengths and values."""
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from flight_analysis.bag_writer import TYPESTORE
from flight_ros import cdr
from flight_ros import messages as m
from geometry_msgs.msg import PoseStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState

RNG = np.random.default_rng(7)
FRAMES = ["", "a", "ab", "abc", "base_link_frd", "map_ned", "x" * 13]


def _samples():
    for frame in FRAMES:
        ns = int(RNG.integers(0, 10**12))
        imu = m.imu_msg(ns, RNG.normal(size=3), RNG.normal(size=3))
        imu.header.frame_id = frame
        imu.angular_velocity_covariance[:] = RNG.normal(size=9)
        odom = m.odom_msg(ns, RNG.normal(size=16), twist_body=True, child=frame[::-1])
        odom.header.frame_id = frame
        odom.pose.covariance[:] = RNG.normal(size=36)
        odom.twist.covariance[:] = RNG.normal(size=36)
        js = m.rotor_msg(ns, RNG.uniform(3000, 12000, 4))
        js.header.frame_id = frame
        js.position = [float(v) for v in RNG.normal(size=len(frame) % 3)]
        js.name = [frame + str(i) for i in range(4)]
        yield imu
        yield odom
        yield js
        yield m.pose_msg(ns, RNG.normal(size=3), RNG.normal(size=4))
        v = m.vector_msg(ns, RNG.normal(size=3), frame)
        yield v
        yield Clock(clock=m.to_stamp(ns))
    yield JointState()


def _equal(a, b) -> bool:
    if hasattr(a, "get_fields_and_field_types"):
        return all(_equal(getattr(a, f), getattr(b, f)) for f in a.get_fields_and_field_types())
    if isinstance(a, (list, tuple)) or hasattr(a, "__len__") and not isinstance(a, str):
        return len(a) == len(b) and all(_equal(x, y) for x, y in zip(a, b))
    return a == b


@pytest.mark.parametrize("msg", list(_samples()), ids=lambda x: type(x).__name__)
def test_fast_cdr_decodes_to_the_same_message(msg):
    data = cdr.serialize(msg)
    assert _equal(deserialize_message(data, type(msg)), msg)
    # rclpy pads the whole buffer to a multiple of 8 bytes; the encoding itself is the same
    assert 0 <= len(serialize_message(msg)) - len(data) <= 8
    msgtype = {Imu: "sensor_msgs/msg/Imu", Odometry: "nav_msgs/msg/Odometry", JointState: "sensor_msgs/msg/JointState",
               PoseStamped: "geometry_msgs/msg/PoseStamped", Vector3Stamped: "geometry_msgs/msg/Vector3Stamped",
               Clock: "rosgraph_msgs/msg/Clock"}[type(msg)]
    TYPESTORE.deserialize_cdr(data, msgtype)  # rosbags' strict reader takes it too


def _same_fields(view, msg) -> bool:
    """A decoded view reads as the message: every field, by name, down to the numbers."""
    if hasattr(msg, "get_fields_and_field_types"):
        return all(_same_fields(getattr(view, f), getattr(msg, f)) for f in msg.get_fields_and_field_types())
    if isinstance(msg, str):
        return view == msg
    if hasattr(msg, "__len__"):
        return len(view) == len(msg) and all(_same_fields(x, y) for x, y in zip(view, msg))
    return view == msg


@pytest.mark.parametrize("msg", [s for s in _samples() if cdr.deserializer(type(s)) is not None],
                         ids=lambda x: type(x).__name__)
def test_fast_decode_reads_as_the_message(msg):
    decode = cdr.deserializer(type(msg))
    for data in (cdr.serialize(msg), serialize_message(msg)):  # ours, and rclpy's own (padded) bytes
        view = decode(data)
        assert _same_fields(view, msg)
        assert type(view).__name__ == type(msg).__name__


@pytest.mark.parametrize("msg", [s for s in _samples() if cdr.deserializer(type(s)) is not None],
                         ids=lambda x: type(x).__name__)
def test_the_one_reader_reads_big_endian_bytes_as_the_message(msg):
    # quad_model.cdr_views reads both byte orders: the nodes' inputs and the bags' records alike
    from quad_model import cdr_views

    name = f"{type(msg).__module__.split('.')[0]}/msg/{type(msg).__name__}"
    little = cdr.serialize(msg)
    big = bytes(TYPESTORE.serialize_cdr(TYPESTORE.deserialize_cdr(little, name), name, little_endian=False))
    assert big[:2] == b"\x00\x00"
    assert _same_fields(cdr_views.reader(name)(big), msg) and _same_fields(cdr.deserializer(type(msg))(big), msg)
    assert cdr_views.leading_stamp_ns(big) == cdr_views.leading_stamp_ns(little)


@pytest.mark.parametrize("msg", [m.imu_msg(5, np.ones(3), np.ones(3)), m.odom_msg(5, np.ones(12), True),
                                 m.rotor_msg(5, np.ones(4)), m.vector_msg(5, np.ones(3))],
                         ids=lambda x: type(x).__name__)
def test_bytes_that_do_not_decode_raise_an_error_naming_the_type(msg):
    decode = cdr.deserializer(type(msg))
    data = cdr.serialize(msg)
    for bad in (data[: len(data) // 2], data[:14], data[:4] + b"\xff" * (len(data) - 4)):
        with pytest.raises(cdr.MalformedMessage, match=type(msg).__name__):
            decode(bad)
    # another encapsulation (here a corrupt one) goes to rclpy's deserializer, whose error is named too
    with pytest.raises(cdr.MalformedMessage, match=type(msg).__name__):
        decode(b"\x00\x07\x00\x00" + data[4:20])


def test_only_the_stream_types_have_a_fast_decoder():
    from std_msgs.msg import String

    assert cdr.deserializer(String) is None


@pytest.mark.parametrize("msg", list(_samples()), ids=lambda x: type(x).__name__)
def test_the_stamp_is_read_from_the_bytes_alone(msg):
    stamp = msg.clock if isinstance(msg, Clock) else msg.header.stamp
    assert cdr.leading_stamp_ns(cdr.serialize(msg)) == m.stamp_ns(stamp)


def _view_samples():
    """The view's types (flight_ros.view): TFMessage and Path, of 0..3 entries, every frame length."""
    from tf2_msgs.msg import TFMessage

    from flight_ros import view

    for i, frame in enumerate(FRAMES):
        ns = int(RNG.integers(0, 10**12))
        tfs = [view.transform(ns + k, frame, frame[::-1] + "c" * k, RNG.normal(size=3), RNG.normal(size=4))
               for k in range(i % 4)]
        yield TFMessage(transforms=tfs)
        path = view.path_msg(ns, np.arange(i % 4) * 0.1, RNG.normal(size=(i % 4, 3)), RNG.normal(size=i % 4))
        path.header.frame_id = frame
        for ps in path.poses:
            ps.header.frame_id = frame[: i % 5]
        yield path


@pytest.mark.parametrize("msg", list(_view_samples()), ids=lambda x: type(x).__name__)
def test_the_view_types_encode_as_rclpy_does(msg):
    data = cdr.serialize(msg)
    assert type(msg) in cdr._BY_TYPE   # the fast encoder, not rclpy's fallback
    assert _equal(deserialize_message(data, type(msg)), msg)
    assert 0 <= len(serialize_message(msg)) - len(data) <= 8
    msgtype = "tf2_msgs/msg/TFMessage" if hasattr(msg, "transforms") else "nav_msgs/msg/Path"
    TYPESTORE.deserialize_cdr(data, msgtype)
    # the recorder's log time: a Path's header stamp, a TFMessage's first transform's (None: empty)
    stamp = cdr.stamp_reader(msgtype)(data)
    if hasattr(msg, "transforms"):
        assert stamp == (m.stamp_ns(msg.transforms[0].header.stamp) if msg.transforms else None)
    else:
        assert stamp == m.stamp_ns(msg.header.stamp)
