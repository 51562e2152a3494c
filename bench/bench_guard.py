"""Cost of the run's signatures per message: stream trailers (guard.StreamSigner / StreamGate) for
the graph's message sizes, events (sign_event / EventGate) and the controller's command tag.

Prints figures only; never a pass/fail verdict. Run: .venv/bin/python bench/bench_guard.py
"""
from __future__ import annotations

import json
import time

from quad_model import guard

N = 50_000


def per_call_us(fn, n: int = N) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def main() -> None:
    key = bytes.fromhex(guard.new_key())
    print(f"{'message':<28s} {'bytes':>6s} {'sign [us]':>10s} {'check [us]':>11s}")
    # CDR sizes of the graph's stream types (flight_ros.cdr.serialize of a filled message)
    for name, size in (("rosgraph Clock-sized", 16), ("JointState (rotor_cmd)", 104),
                       ("Vector3Stamped", 60), ("Imu", 316), ("Odometry (state/odom)", 724)):
        payload = b"\x00\x01\x00\x00" + bytes(size - 4)
        signer, gate = guard.StreamSigner(key, "/topic", "plant"), guard.StreamGate(key, "/topic", ("plant",))
        sign = per_call_us(lambda: signer.sign(payload))
        both = per_call_us(lambda: gate.check(signer.sign(payload)))
        print(f"{name:<28s} {size:6d} {sign:10.2f} {both - sign:11.2f}")
    body = json.dumps({"event": "target", "t": 1.234, "index": 2, "src": "gcnet_controller", "session": "ab12cd34",
                       "seq": 1})
    gate = guard.EventGate(key)
    seq = iter(range(1, 10 ** 9))
    sign = per_call_us(lambda: guard.sign_event(key, body))
    both = per_call_us(lambda: gate.check(guard.sign_event(key, body.replace('"seq": 1', f'"seq": {next(seq)}'))))
    print(f"{'event (flight/events)':<28s} {len(body):6d} {sign:10.2f} {both - sign:11.2f}")
    v, names = (1000.0, 1001.0, 1002.0, 1003.0), ("rotor_1", "rotor_2", "rotor_3", "rotor_4")
    tag = guard.tag(key, 123, v, names)
    print(f"{'rotor_cmd tag (frame_id)':<28s} {'':>6s} {per_call_us(lambda: guard.tag(key, 123, v, names)):10.2f} "
          f"{per_call_us(lambda: guard.verify(key, 123, v, tag, names)):11.2f}")


if __name__ == "__main__":
    main()
