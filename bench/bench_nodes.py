"""Per-node compute per tick without DDS or a plant: each node fed a recorded flight's inputs.

Flies nothing: reads a bag (default: flies one short lockstep flight first and uses its bag),
builds each named node alone in an intra-process bus that stands in for its publishers, with
the run's own parameters (its params.yaml), and hands it every recorded message of its input
topics in recorded order. Prints, per node, the wall time its callbacks took per tick (mean,
p50, p99 from its TickTimer) and for the whole replay: what the node costs the composed graph,
without the executor, the plant or the messages' way between nodes.

Figures only; never pass/fail. Compare two versions of the code within one run of farm-bench.
Run: .venv/bin/python bench/bench_nodes.py [--bag BAG] [--nodes ekf,moment_estimator,gcnet_controller]
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from rosbags.rosbag2 import Reader


def _flight(out: str, scenario: str, duration: float) -> Path:
    from flight_bringup.launcher import run_scenario
    from flight_bringup.scenario import load_scenario

    return Path(run_scenario(load_scenario(scenario, {"duration": duration}), out, "nodes", progress=False).bag)


def _replay(node_name: str, bag: Path, params_file: Path, repeat: int) -> dict:
    import rclpy
    from rclpy.serialization import deserialize_message

    from flight_bringup.recorder_node import msg_class
    from flight_ros import intra
    from flight_ros.container import registered_nodes

    make = registered_nodes()[node_name].load()
    rclpy.init(args=["bench_nodes", "--ros-args", "--params-file", str(params_file)])
    try:
        bus = intra.IntraProcessBus()
        for topic in make.SUBSCRIBES:   # the bus stands in for every publisher of the node's inputs
            bus.add_publisher("/" + topic)
        with intra.building(bus):
            node = make()
        bus.finalize()
        inputs = {"/" + t for t in make.SUBSCRIBES}
        types: dict[str, type] = {}
        msgs = []
        with Reader(bag) as reader:
            for conn, _t, raw in reader.messages():
                if conn.topic in inputs:
                    cls = types.setdefault(conn.msgtype, msg_class(conn.msgtype))
                    msgs.append((conn.topic, deserialize_message(raw, cls)))
        t0 = time.perf_counter()
        for _ in range(repeat):
            for topic, msg in msgs:
                bus.deliver(topic, msg)
                bus.drain()
        wall = time.perf_counter() - t0
        summary = node.tick_timer.summary()
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
    return {"node": node_name, "messages": len(msgs) * repeat, "wall": wall, **summary}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bag", type=Path, help="a recorded flight (its run folder BAG.run holds params.yaml)")
    ap.add_argument("--scenario", default="hover_square_adaptive_roll", help="flown when no --bag is given")
    ap.add_argument("--duration", type=float, default=6.0, help="sim seconds of that flight")
    ap.add_argument("--nodes", default="ekf,moment_estimator,gcnet_controller")
    ap.add_argument("--repeat", type=int, default=1, help="replays of the bag per node")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as out:
        bag = args.bag or _flight(out, args.scenario, args.duration)
        params = bag.with_name(bag.name + ".run") / "params.yaml"
        if not params.exists():
            raise SystemExit(f"bench_nodes: no {params} beside the bag (fly it with flight-run)")
        print(f"== per-node compute, replaying {bag} ({args.repeat}x)")
        print(f"{'node':18s} {'messages':>8s} {'ticks':>6s} {'mean us':>8s} {'p50 us':>7s} {'p99 us':>7s} {'wall s':>7s}")
        for name in filter(None, args.nodes.split(",")):
            r = _replay(name, bag, params, args.repeat)
            us = {k: (r[k] or 0.0) * 1e3 for k in ("mean_ms", "p50_ms", "p99_ms")}
            print(f"{name:18s} {r['messages']:8d} {r['n']:6d} {us['mean_ms']:8.1f} {us['p50_ms']:7.1f} "
                  f"{us['p99_ms']:7.1f} {r['wall']:7.2f}")


if __name__ == "__main__":
    main()
