"""One robustness sweep flown three ways: one process, local worker processes (--jobs 2), and a
2-worker Dask LocalCluster; prints each wall time, the ratios, and whether the points are the
same.

The sweep: the nominal and adaptive hover networks on the thrust-coefficient and roll-moment
axes, 50 initial states per point (40 points, 2,000 flights), in chunks of 5 points so that
both workers have batches to fly. Prints figures only; never a pass/fail verdict. Run:
make bench, or .venv/bin/python bench/bench_robustness.py
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

CONTROLLERS = ["hover_nominal", "hover_adaptive"]
AXES = ["kw", "moment"]


def main() -> None:
    from distributed import LocalCluster

    from flight_campaigns.robustness import sweep

    quiet = (lambda _line: None)
    strip = (lambda points: [{k: v for k, v in p.items() if k != "wall_s"} for p in points])
    with tempfile.TemporaryDirectory() as tmp:
        walls, results = {}, {}
        for name, kw in (("1 process", dict(jobs=1)), ("2 processes", dict(jobs=2))):
            t0 = time.perf_counter()
            results[name] = sweep(Path(tmp) / name, CONTROLLERS, AXES, 50, chunk=5, progress=quiet, **kw)
            walls[name] = time.perf_counter() - t0
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
            t0 = time.perf_counter()
            results["dask, 2 workers"] = sweep(Path(tmp) / "dask", CONTROLLERS, AXES, 50, chunk=5, progress=quiet,
                                               scheduler=cluster.scheduler_address)
            walls["dask, 2 workers"] = time.perf_counter() - t0
    n = len(results["1 process"])
    print(f"sweep: {' + '.join(CONTROLLERS)} x {' + '.join(AXES)}: {n} points x 50 flights")
    print(f"{'how':18s} {'wall [s]':>9s} {'vs 1 process':>13s}  same points")
    for name, wall in walls.items():
        same = strip(results[name]) == strip(results["1 process"])
        print(f"{name:18s} {wall:9.1f} {walls['1 process'] / wall:12.2f}x  {same}")


if __name__ == "__main__":
    main()
