"""Speed of the flight graph: process arrangements side by side, and free-running deadlines.

Part 1 (lockstep, 500 Hz): flies one scenario (default: adaptive hover with every node, the
moment estimator and the recorder, default noise) once per process arrangement -- ``separate``
(one process per node), ``chain`` (tick chain composed, recorder apart), ``all`` (one container)
-- in this one run, and prints each real-time factor (the plant's own clock while flying), the
ratios to ``separate``, CPU seconds per process, command latency, messages lost (recorded vs published)
and command timeouts.

Part 2 (free-running, composed unless --free-compose says otherwise): flies the G&CNet and the
DFBC for --free-duration sim seconds against the wall clock and prints the command latency (p50 /
p99 / max, late commands included), missed deadlines, failsafes and whether it crashed.

Figures only; never pass/fail (the machines are noisy: compare within one run). Before and after
the flights it prints the host's speed at this kind of work (``host_speed``: the EKF alone on one
core; ``reference_speed``: a fixed workload that no change of this project moves), so that figures
of different days can be told apart from changes of the code.
``--rounds N`` flies the arrangements N times in turn and prints each arrangement's median (and its
ratio to separate's median): on a machine whose speed drifts, single flights compare poorly.

Run: .venv/bin/python bench/bench_graph.py [--duration 10] [--free-duration 20] [--arrangements all,separate]
     [--rounds 3] [--free-compose separate]
"""
from __future__ import annotations

import argparse
import statistics
import tempfile
import threading
import time

import numpy as np
import psutil

from flight_analysis.bag_reader import read_flight
from flight_bringup.launcher import run_scenario
from flight_bringup.scenario import load_scenario


def reference_speed(repeats: int = 3) -> float:
    """One core's speed at a fixed workload that no change of this project moves [k steps/s]:
    Python float arithmetic, math calls and small numpy arrays (the mix of a node's tick), best of
    ``repeats`` passes (~0.05 s each). Figures of different versions and days compare on it."""
    import math

    def work(n: int = 100_000) -> float:
        x, acc = np.zeros(16), 0.0
        for i in range(n):
            a = i * 1e-4
            acc += math.sin(a) * math.cos(a) + a * a
            x[i % 16] = acc
            if i % 8 == 0:
                x = x * 0.5 + 0.25
        return acc

    best = 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        work()
        best = max(best, 100.0 / (time.perf_counter() - t0))
    return best


def _cpu_monitor(cpu: dict[str, float], stop: threading.Event):
    def monitor(procs):
        handles = {n: psutil.Process(p.pid) for n, p in procs.items()}

        def sample():
            while not stop.is_set():
                for n, h in handles.items():
                    try:
                        t = h.cpu_times()
                        kids = sum(c.cpu_times().user + c.cpu_times().system for c in h.children(recursive=True))
                        cpu[n] = t.user + t.system + kids
                    except psutil.Error:
                        pass
                time.sleep(0.2)
        threading.Thread(target=sample, daemon=True).start()
    return monitor


def host_speed(repeats: int = 3) -> float:
    """One core's speed at the graph's kind of work [imu samples/s]: the EKF alone (its compiled
    steps amid Python floats and small numpy arrays, as in every node's tick) over 1 s of a
    synthetic flight with 120 Hz poses, best of ``repeats`` passes (~0.1 s each). The machines
    here drift by up to a third within a day; this says how fast the host was while the figures
    were taken. It runs this project's EKF, so it rises with each EKF speed-up (on one host:
    ~6,800 with the EKF in Python and numpy, ~10,500 with its prediction compiled, ~21,000 with
    every step compiled): across versions, compare ``reference_speed``."""
    from quad_model import load_params
    from state_estimator import EkfConfig, MocapImuEkf
    from state_estimator.synthetic_flight import feed_ekf, figure_eight, fly_reference, synthesize_imu, synthesize_mocap

    p = load_params()
    fl = fly_reference(p, figure_eight(), 1.0)
    rng = np.random.default_rng(0)
    imu, mocap = synthesize_imu(fl, p, rng), synthesize_mocap(fl, rng, latency=0.01)
    best = 0.0
    for _ in range(repeats):
        ekf = MocapImuEkf(EkfConfig.load(p.gravity))
        t0 = time.perf_counter()
        feed_ekf(ekf, imu, mocap)
        best = max(best, imu.t.size / (time.perf_counter() - t0))
    return best


def lockstep(scenario: str, duration: float, arrangement: str, out: str, round_: int = 0) -> dict:
    s = load_scenario(scenario, {"duration": duration})
    cpu: dict[str, float] = {}
    stop = threading.Event()
    res = run_scenario(s, out, f"lockstep_{arrangement}_{round_}", on_started=_cpu_monitor(cpu, stop),
                       progress=False, compose=arrangement)
    stop.set()
    f = read_flight(res.bag)
    end = f.event("end")
    if end is None:
        raise SystemExit(f"bench: the {arrangement} flight's bag {res.bag} has no end event; logs in {res.run_dir}")
    ticks = end["ticks"]
    sm = res.summary
    lost = {"imu": ticks - len(f.imu), "ground_truth": ticks - len(f.truth), "rotor_cmd": ticks - len(f.cmd)}
    flying = sm["sim_time_s"] / sm["real_time_factor"]
    return {"arrangement": arrangement, "round": round_, "rtf": sm["real_time_factor"], "wall": res.wall_s, "flying": flying,
            "cpu": cpu, "lost": lost, "timeouts": sm["cmd_timeouts"],
            "latency": sm["timing"]["cmd_latency_ms"], "misses": sm["timing"]["deadline_misses"],
            "compute": sm["timing"]["compute_per_tick_ms"]}


def free_running(scenario: str, duration: float, out: str, name: str, arrangement: str = "all") -> dict:
    s = load_scenario(scenario, {"duration": duration, "lockstep": False})
    res = run_scenario(s, out, name, progress=False, compose=arrangement)
    sm = res.summary
    return {"scenario": scenario, "rtf": sm["real_time_factor"], "latency": sm["timing"]["cmd_latency_ms"],
            "misses": sm["timing"]["deadline_misses"], "lateness": sm["timing"]["tick_lateness_ms"],
            "failsafes": sm["failsafes"], "crashed": sm["crashed"], "crash": sm["crash_reason"],
            "ticks": (read_flight(res.bag).event("end") or {}).get("ticks")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0, help="sim seconds of each lockstep flight")
    ap.add_argument("--scenario", default="hover_square_adaptive_roll",
                    help="lockstep scenario; the default runs every node (adaptive: with the moment estimator)")
    ap.add_argument("--arrangements", default="separate,chain,all")
    ap.add_argument("--free-duration", type=float, default=20.0, help="sim seconds of each free-running flight (0: skip them)")
    ap.add_argument("--free", default="track_gcnet,track_dfbc", help="free-running scenarios ('' to skip)")
    ap.add_argument("--free-compose", default="all", help="process arrangement of the free-running flights")
    ap.add_argument("--rounds", type=int, default=1,
                    help="fly the arrangements this many times, in turn, and compare their medians (the machine's "
                         "speed drifts between flights)")
    args = ap.parse_args()
    if args.duration <= 0 or args.free_duration < 0 or args.rounds < 1:
        ap.error("--duration and --rounds must be positive and --free-duration not negative")
    arrangements = [a for a in args.arrangements.split(",") if a]
    speed_before, ref_before = host_speed(), reference_speed()
    with tempfile.TemporaryDirectory() as out:
        runs = [lockstep(args.scenario, args.duration, a, out, k) for k in range(args.rounds) for a in arrangements]
        print(f"== lockstep, {args.scenario}, {args.duration:g} sim s at 500 Hz (real-time factor: plant's clock "
              f"while flying)")
        median = {a: statistics.median(r["rtf"] for r in runs if r["arrangement"] == a) for a in arrangements}
        base = median.get("separate")
        print(f"{'arrangement':12s} {'x real time':>11s} {'vs separate':>11s} {'wall [s]':>9s} {'lat p50/p99/max [ms]':>22s}"
              f" {'>T':>5s} {'timeouts':>8s}  lost (imu, truth, cmd)")
        for r in runs:
            lat = r["latency"]
            # within a round: the flights next to each other, as alike in the machine's speed as can be
            same = next((q["rtf"] for q in runs if q["arrangement"] == "separate" and q["round"] == r["round"]), None)
            ratio = f"{r['rtf'] / same:.2f}x" if same else "-"
            name = r["arrangement"] + (f" #{r['round'] + 1}" if args.rounds > 1 else "")
            print(f"{name:12s} {r['rtf']:11.3f} {ratio:>11s} {r['wall']:9.1f} "
                  f"{lat['p50_ms']:6.3f}/{lat['p99_ms']:6.3f}/{lat['max_ms']:7.3f} {r['misses']:5d} {r['timeouts']:8d}  "
                  f"{r['lost']['imu']}, {r['lost']['ground_truth']}, {r['lost']['rotor_cmd']}")
        if args.rounds > 1:
            for a in arrangements:
                rtfs = [r["rtf"] for r in runs if r["arrangement"] == a]
                ratio = f", {median[a] / base:.2f}x separate's" if base and a != "separate" else ""
                print(f"  {a}: median {median[a]:.3f}x real time over {args.rounds} rounds (min {min(rtfs):.3f}, "
                      f"max {max(rtfs):.3f}){ratio}")
        for r in runs if args.rounds == 1 else []:
            cpu = ", ".join(f"{n} {c:.1f}" for n, c in sorted(r["cpu"].items(), key=lambda kv: -kv[1]))
            comp = ", ".join(f"{n} {c['p50_ms']:.3f}" for n, c in r["compute"].items() if c.get("p50_ms") is not None)
            print(f"  {r['arrangement']}: CPU s per process (with children and start-up) over {r['flying']:.1f} s of "
                  f"flight: {cpu}; compute p50 per tick [ms]: {comp}")
        free = [free_running(sc, args.free_duration, out, f"free_{sc}", args.free_compose)
                for sc in args.free.split(",") if sc and args.free_duration > 0]
        if free:
            print(f"== free-running against the wall clock, {args.free_compose}, {args.free_duration:g} sim s "
                  f"(deadline: one control period, 2 ms)")
            print(f"{'scenario':14s} {'sim/wall':>8s} {'lat p50/p99/max [ms]':>22s} {'missed':>7s} {'late p99 [ms]':>13s}"
                  f" {'failsafes':>9s}  result")
            for r in free:
                lat, late = r["latency"], r["lateness"]
                print(f"{r['scenario']:14s} {r['rtf']:8.3f} {lat['p50_ms']:6.3f}/{lat['p99_ms']:6.3f}/{lat['max_ms']:7.3f} "
                      f"{r['misses']:7d} {late['p99_ms'] or 0:13.3f} {r['failsafes']:9d}  "
                      f"{'CRASH (' + r['crash'] + ')' if r['crashed'] else 'no crash'} after {r['ticks']} ticks")
    print(f"== host speed, one core: the EKF alone {speed_before:,.0f} imu samples/s before the flights, "
          f"{host_speed():,.0f} after; the fixed reference workload {ref_before:,.0f} k steps/s before, "
          f"{reference_speed():,.0f} after (it compares across versions)")


if __name__ == "__main__":
    main()
