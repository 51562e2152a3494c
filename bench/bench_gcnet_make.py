"""Benchmark of gcnet-make (issue 30, item 3): from nothing to a Crazyflie hover_nominal network,
judged on fresh solved box draws, within a wall budget; prints the figures, decides nothing.

    .venv/bin/python bench/bench_gcnet_make.py [--vehicle crazyflie] [--budget-minutes 30] [--fresh 1000]

The goal it measures: >= 99 % reach-and-hold on 1,000 fresh box draws and a median energy over the
optimal one <= 1.02, in <= 30 min wall on 2 cores. Its output folder is out/bench_make/<vehicle>
(a second run reuses what the first made: delete the folder to time from nothing).
"""
from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path

from gcnet_training.make import main


def run() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--vehicle", default="crazyflie")
    ap.add_argument("--budget-minutes", type=float, default=30.0)
    ap.add_argument("--fresh", type=int, default=1000)
    ap.add_argument("--keep", action="store_true", help="reuse an earlier run's output instead of starting from nothing")
    args = ap.parse_args()
    out = Path("out/bench_make") / args.vehicle
    if out.exists() and not args.keep:
        shutil.rmtree(out)
    t0 = time.monotonic()
    code = main(["--vehicle", args.vehicle, "--task", "hover", "--variant", "nominal", "--budget-minutes",
                 str(args.budget_minutes), "--fresh", str(args.fresh), "--out", str(out)])
    wall = time.monotonic() - t0
    v = json.loads((out / "make.json").read_text()).get("verdict", {})
    print(f"gcnet-make {args.vehicle} hover nominal: exit {code}, {wall / 60:.1f} min wall (budget "
          f"{args.budget_minutes:g}); reach-and-hold {v.get('success')}/{v.get('n')} fresh draws, median "
          f"energy / optimal {v.get('energy_ratio_median')}")


if __name__ == "__main__":
    run()
