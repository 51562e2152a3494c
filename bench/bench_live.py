"""Cost of the live view (flight-run --live) to a lockstep flight: the same scenario flown without
it, with it and nobody watching, and with it and a viewer subscribed, in turn, several rounds.

Prints each flight's real-time factor (the plant's clock while flying), the CPU seconds of its
processes (the container with the nodes and the recorder, the bag writer, the live process), the
live view's batches streamed and dropped and the viewer's messages received, then each mode's
median and its ratio to the median without the live view. Figures only, never pass/fail: the
machine's speed drifts, so the modes alternate within each round and the medians are compared.

Then the live view's cost on the recorder's own thread (the tick's, in the default arrangement),
which no load of the machine blurs: a recorded flight's messages, in the recorder's batches, sent
through a ``LiveSink`` (the pickling and the non-blocking write) and, for comparison, only pickled
as the bag's batches are, in microseconds per batch and in per cent of the flight's flying time
(each batch 10 ms after the last, as they come in flight: measured hot, in a tight loop, both
cost a third of that).

The viewer (``--viewer-topics``, default the state estimate, the commands and the transforms: what
a Foxglove layout plots and draws) is a websockets client in this process, on the same cores as
the flight: its own CPU (Python decoding every frame) is part of what the "viewer" figure costs.

Run: .venv/bin/python bench/bench_live.py [--rounds 5] [--duration 10] [--modes off,live,viewer]
"""
from __future__ import annotations

import argparse
import asyncio
import json
import pickle
import socket
import statistics
import tempfile
import threading
import time

import psutil
import yaml
from rosbags.rosbag2 import Reader

from flight_bringup.live_sink import LiveSink
from flight_bringup.recorder_node import BATCH_MESSAGES

from flight_bringup.launcher import run_scenario
from flight_bringup.scenario import load_scenario

SUBPROTOCOL = "foxglove.sdk.v1"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Viewer(threading.Thread):
    """Connects as soon as the port opens, subscribes to ``topics``, counts message frames until closed."""

    def __init__(self, port: int, topics: set[str]):
        super().__init__(daemon=True)
        self.port, self.topics, self.frames = port, topics, 0

    def run(self) -> None:
        asyncio.run(self._main())

    async def _main(self) -> None:
        import websockets

        deadline = time.monotonic() + 120
        while True:
            try:
                ws = await websockets.connect(f"ws://127.0.0.1:{self.port}", subprotocols=[SUBPROTOCOL],
                                              max_queue=None)
                break
            except OSError:
                if time.monotonic() > deadline:
                    return
                await asyncio.sleep(0.05)
        async with ws:
            channels: dict[str, int] = {}
            while not channels:   # the live view advertises every channel at once (made before its server)
                msg = json.loads(await ws.recv())
                if msg["op"] == "advertise":
                    channels = {c["topic"]: c["id"] for c in msg["channels"]}
            self.topics &= set(channels)
            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": k, "channelId": channels[t]} for k, t in enumerate(sorted(self.topics))]}))
            try:
                async for msg in ws:
                    if isinstance(msg, bytes):
                        self.frames += 1
            except websockets.ConnectionClosed:
                pass


def cpu_monitor(cpu: dict[str, float], stop: threading.Event):
    """on_started: samples the CPU seconds of the run's processes and their children (the bag
    writer, the live process) every 0.1 s until ``stop``; the last sample is the figure."""
    def kind(p: psutil.Process) -> str:
        line = " ".join(p.cmdline())
        return "live" if "live_sink" in line else "writer" if "bag_sink" in line else "container"

    def start(procs) -> None:
        roots = [psutil.Process(p.pid) for p in procs.values()]

        def sample() -> None:
            seen: dict[int, tuple[str, float]] = {}
            while not stop.is_set():
                for root in roots:
                    try:
                        for q in [root, *root.children(recursive=True)]:
                            t = q.cpu_times()
                            seen[q.pid] = (seen.get(q.pid, (None,))[0] or kind(q), t.user + t.system)
                    except psutil.Error:
                        pass
                for name in ("container", "writer", "live"):
                    cpu[name] = sum(c for k, c in seen.values() if k == name)
                time.sleep(0.1)
        threading.Thread(target=sample, daemon=True).start()
    return start


def fly(scenario: str, duration: float, mode: str, out: str, k: int, viewer_topics: set[str]) -> dict:
    s = load_scenario(scenario, {"duration": duration})
    overrides, viewer, port = None, None, None
    if mode != "off":
        port = free_port()
        overrides = {"recorder": {"live_port": port}}
        if mode == "viewer":
            viewer = Viewer(port, set(viewer_topics))
            viewer.start()
    cpu: dict[str, float] = {}
    stop = threading.Event()
    res = run_scenario(s, out, f"{mode}_{k}", progress=False, param_overrides=overrides,
                       on_started=cpu_monitor(cpu, stop))
    stop.set()
    if viewer is not None:
        viewer.join(10)
    meta = yaml.safe_load((res.bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    custom = meta.get("custom_data") or {}
    sm = res.summary
    return {"mode": mode, "round": k, "rtf": sm["real_time_factor"], "wall": res.wall_s, "cpu": cpu, "bag": res.bag,
            "flying": sm["sim_time_s"] / sm["real_time_factor"],
            "timeouts": sm["cmd_timeouts"], "p99": sm["timing"]["cmd_latency_ms"]["p99_ms"],
            "messages": int(custom.get("recorder_messages", 0)),
            "live_batches": custom.get("live_batches", "-"), "live_dropped": custom.get("live_dropped", "-"),
            "frames": viewer.frames if viewer is not None else "-"}


def recorder_side(bag, flying_s: float, repeats: int = 3) -> str:
    """The live view's cost on the recorder's thread, from a recorded flight's messages."""
    with Reader(bag) as reader:
        conns = list(reader.connections)
        msgs = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages(connections=conns)]
        topics = [(c.topic, c.msgtype, []) for c in conns]
    batches = [msgs[i:i + BATCH_MESSAGES] for i in range(0, len(msgs), BATCH_MESSAGES)]
    port = free_port()
    sink = LiveSink(port, topics)
    best_send = best_pickle = float("inf")
    try:
        for _ in range(repeats):
            took = 0.0
            for b in batches:
                t0 = time.perf_counter()
                sink.send(b)
                took += time.perf_counter() - t0
                time.sleep(0.01)   # as in flight: batches come apart (the live process reads meanwhile)
            best_send = min(best_send, took)
            took = 0.0
            for b in batches:
                t0 = time.perf_counter()
                pickle.dumps(b, protocol=pickle.HIGHEST_PROTOCOL)
                took += time.perf_counter() - t0
                time.sleep(0.01)
            best_pickle = min(best_pickle, took)
    finally:
        sink.close()
    n = len(batches)
    return (f"== on the recorder's thread, {len(msgs)} messages of one flight in {n} batches of up to "
            f"{BATCH_MESSAGES}: LiveSink.send {1e6 * best_send / n:.0f} us a batch, {1e3 * best_send:.1f} ms a flight "
            f"({100 * best_send / flying_s:.2f} % of its {flying_s:.1f} s flying); the pickling of the bag's batches "
            f"alone, for comparison, {1e6 * best_pickle / n:.0f} us a batch ({sink.dropped} of {sink.batches + sink.dropped} dropped here)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="hover_square_adaptive_roll", help="lockstep scenario (default: every node)")
    ap.add_argument("--duration", type=float, default=10.0, help="sim seconds of each flight")
    ap.add_argument("--rounds", type=int, default=5, help="rounds; each flies every mode once, in turn")
    ap.add_argument("--modes", default="off,live,viewer",
                    help="off: no live view; live: --live, nobody watching; viewer: --live and a viewer subscribed")
    ap.add_argument("--viewer-topics", default="/state/odom,/rotor_cmd,/tf,/ground_truth/odom",
                    help="the viewer's subscriptions (those that exist in the scenario)")
    args = ap.parse_args()
    modes = [m for m in args.modes.split(",") if m]
    if args.rounds < 1 or args.duration <= 0 or not modes or set(modes) - {"off", "live", "viewer"}:
        ap.error("--rounds and --duration must be positive; --modes from off,live,viewer")
    topics = {t for t in args.viewer_topics.split(",") if t}
    runs = []
    with tempfile.TemporaryDirectory() as out:
        for k in range(args.rounds):
            # the order turns each round, so that no mode always flies first (after a pause) or last
            for mode in modes[k % len(modes):] + modes[:k % len(modes)]:
                runs.append(fly(args.scenario, args.duration, mode, out, k, topics))
                r = runs[-1]
                cpu = ", ".join(f"{n} {c:.2f}" for n, c in r["cpu"].items() if c)
                print(f"round {k + 1} {mode:6s} x real time {r['rtf']:6.3f}  wall {r['wall']:5.1f} s  CPU s: {cpu}  "
                      f"p99 {r['p99']:6.3f} ms  timeouts {r['timeouts']}  messages {r['messages']}  "
                      f"live batches {r['live_batches']} dropped {r['live_dropped']}  viewer frames {r['frames']}",
                      flush=True)
        probe = next((r for r in runs if r["mode"] != "off"), runs[0])
        side = recorder_side(probe["bag"], probe["flying"])
    print(f"== lockstep {args.scenario}, {args.duration:g} sim s, {args.rounds} rounds (modes in turn)")
    median = {m: statistics.median(r["rtf"] for r in runs if r["mode"] == m) for m in modes}
    for m in modes:
        rtfs = [r["rtf"] for r in runs if r["mode"] == m]
        ratio = f", {median[m] / median['off']:.3f} of off's" if "off" in median and m != "off" else ""
        print(f"  {m:6s}: median {median[m]:.3f}x real time (min {min(rtfs):.3f}, max {max(rtfs):.3f}){ratio}")
    if "off" in modes:
        for m in modes:
            if m == "off":
                continue
            # within a round: the flights next to each other, as alike in the machine's speed as can be
            pairs = [next(r["rtf"] for r in runs if r["mode"] == m and r["round"] == k) /
                     next(r["rtf"] for r in runs if r["mode"] == "off" and r["round"] == k) for k in range(args.rounds)]
            print(f"  {m}/off per round: {', '.join(f'{p:.3f}' for p in pairs)}; median {statistics.median(pairs):.3f}")
    for m in modes:
        per = {n: statistics.median(r["cpu"].get(n, 0.0) for r in runs if r["mode"] == m)
               for n in ("container", "writer", "live")}
        print(f"  {m:6s}: CPU s per flight (median): " + ", ".join(f"{n} {c:.2f}" for n, c in per.items()))
    print(side)


if __name__ == "__main__":
    main()
