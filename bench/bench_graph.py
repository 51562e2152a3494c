"""Real-time factor of the whole flight graph in lockstep at 500 Hz, CPU per node, messages lost.

Flies the adaptive hover scenario (plant + inline mocap, EKF, moment estimator, G&CNet,
recorder: every node) for --duration sim seconds. Prints figures only; never pass/fail.
Run: .venv/bin/python bench/bench_graph.py [--duration 10]
"""
from __future__ import annotations

import argparse
import tempfile
import threading
import time

import psutil

from flight_analysis.bag_reader import read_flight
from flight_bringup.launcher import run_scenario
from flight_bringup.scenario import load_scenario


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--scenario", default="hover_square_adaptive_roll",
                    help="any scenario; the default runs every node (adaptive: with the moment estimator)")
    args = ap.parse_args()
    s = load_scenario(args.scenario, {"duration": args.duration})
    cpu: dict[str, float] = {}
    stop = threading.Event()

    def monitor(procs):
        handles = {n: psutil.Process(p.pid) for n, p in procs.items()}
        for h in handles.values():
            h.cpu_percent(None)

        def sample():
            while not stop.is_set():
                for n, h in handles.items():
                    try:
                        t = h.cpu_times()
                        cpu[n] = t.user + t.system
                    except psutil.Error:
                        pass
                time.sleep(0.2)
        threading.Thread(target=sample, daemon=True).start()

    with tempfile.TemporaryDirectory() as out:
        t0 = time.monotonic()
        res = run_scenario(s, out, "bench", on_started=monitor, progress=False)
        stop.set()
        wall = time.monotonic() - t0
        f = read_flight(res.bag)
        ticks = f.event("end")["ticks"]
        sm = res.summary
        print(f"scenario {s.name}: {args.duration:.1f} sim s in {wall:.1f} s wall including start-up "
              f"({sm['real_time_factor']}x real time while flying, plant's own clock)")
        print(f"nodes: {', '.join(sorted(cpu))}")
        flying = sm["sim_time_s"] / sm["real_time_factor"] if sm.get("real_time_factor") else float("nan")
        print(f"{'node':20s} {'CPU [s]':>8s} {'CPU / flight wall':>18s}")
        for n in sorted(cpu, key=lambda k: -cpu[k]):
            print(f"{n:20s} {cpu[n]:8.2f} {cpu[n] / flying:17.0%}")
        print(f"ticks {ticks}; recorded imu {len(f.imu)}, rotor_cmd {len(f.cmd)}, state {len(f.state)}, "
              f"ground truth {len(f.truth)}; command timeouts {sm['cmd_timeouts']}")
        print(f"messages lost: imu {ticks - len(f.imu)}, ground truth {ticks - len(f.truth)} "
              f"(recorded vs published)")


if __name__ == "__main__":
    main()
