"""guard.StreamSigner / StreamGate on CDR bytes: what a gate takes and what it refuses, by reason."""
from __future__ import annotations

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from flight_ros.cdr import deserializer
from quad_model import guard

KEY = bytes.fromhex(guard.new_key())


def rotor_cmd(names=("rotor_1", "rotor_2", "rotor_3", "rotor_4")) -> bytes:
    m = JointState(name=list(names), velocity=[900.0, 910.0, 920.0, 930.0])
    m.header.stamp.sec, m.header.stamp.nanosec = 1, 2_000_000
    return serialize_message(m)


@pytest.mark.parametrize("size", [13, 14, 15, 16, 104, 725])
def test_signed_bytes_pass_once_keep_their_payload_and_stay_4_aligned(size):
    # DDS pads payloads to 4 bytes: a trailer read from the end must not move
    signer, gate = guard.StreamSigner(KEY, "/imu", "plant"), guard.StreamGate(KEY, "/imu", ("plant",))
    payload = b"\x00\x01\x00\x00" + bytes(range(size - 4)) if size < 260 else b"\x00\x01\x00\x00" + bytes(size - 4)
    data = signer.sign(payload)
    assert len(data) % 4 == 0
    assert gate.check(data) == payload
    assert gate.check(data) is None and gate.last_reason == "replay"   # the same message again
    assert gate.check(signer.sign(payload)) == payload                  # the next one of that sender
    assert gate.refused == {"replay": 1}


def test_rclpy_and_our_views_read_a_signed_message_as_the_plain_one():
    data = guard.StreamSigner(KEY, "/rotor_cmd", "gcnet_controller").sign(rotor_cmd())
    assert list(deserialize_message(data, JointState).velocity) == [900.0, 910.0, 920.0, 930.0]
    assert list(deserializer(JointState)(data).velocity) == [900.0, 910.0, 920.0, 930.0]


def test_every_forgery_is_refused_with_its_reason():
    gate = guard.StreamGate(KEY, "/rotor_cmd", ("gcnet_controller",))
    genuine = guard.StreamSigner(KEY, "/rotor_cmd", "gcnet_controller")
    payload = rotor_cmd()
    data = genuine.sign(payload)
    cases = {
        "unsigned": [rotor_cmd(), b"", b"\x00\x01"],
        "bad tag": [
            data[:20] + bytes([data[20] ^ 1]) + data[21:],                       # a byte of the payload
            data.replace(b"rotor_1", b"rotor_X"),                                  # names changed
            guard.StreamSigner(bytes(16), "/rotor_cmd", "gcnet_controller").sign(rotor_cmd()),   # another key
            guard.StreamSigner(KEY, "/state/odom", "gcnet_controller").sign(rotor_cmd()),        # another topic
        ],
        "unknown sender": [guard.StreamSigner(KEY, "/rotor_cmd", "rogue_commander").sign(rotor_cmd())],
    }
    for why, forged in cases.items():
        for f in forged:
            assert gate.check(f) is None and gate.last_reason == why, (why, f[:40])
    assert gate.check(data) == payload
    older = genuine.sign(rotor_cmd())
    newer = genuine.sign(rotor_cmd())
    assert gate.check(newer) is not None
    assert gate.check(older) is None and gate.last_reason == "replay"             # reordered
    assert gate.refused == {"unsigned": 3, "bad tag": 4, "unknown sender": 1, "replay": 1}
    # a permuted-names message is another payload: the genuine tag no longer covers it
    swapped = bytearray(newer)
    i, j = swapped.index(b"rotor_1"), swapped.index(b"rotor_2")
    swapped[i:i + 7], swapped[j:j + 7] = b"rotor_2", b"rotor_1"
    assert guard.StreamGate(KEY, "/rotor_cmd").check(bytes(swapped)) is None


def test_a_signer_needs_a_key_and_a_role():
    with pytest.raises(ValueError, match="key"):
        guard.StreamSigner(b"", "/imu", "plant")
    with pytest.raises(ValueError, match="role"):
        guard.StreamSigner(KEY, "/imu", "")
