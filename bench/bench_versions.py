"""The graph's speed at two versions of the code, side by side in one run: flights of the working
tree alternated with flights of another commit (a git worktree of it, put first on PYTHONPATH so
that every node process of its flights runs its code), and the ratio of their real-time factors.

What it prints: each pair's real-time factors (the plant's own clock while flying) and their ratio,
then the medians and the median of the pairs' ratios, and whether the two versions flew the same
flight bit for bit (every command, true state and estimate of each pair's bags: in lockstep a
change that is not meant to change a flight must not). Figures only, never pass/fail: the machines
are noisy, and only ratios of one run compare. Both versions share the venv (its packages and
built message types), so a commit that needs other packages than the venv holds cannot be measured
this way.

Run: .venv/bin/python bench/bench_versions.py [--base REV (default HEAD)] [--scenario hover_square_adaptive_roll]
     [--duration 12] [--pairs 4] [--compose all]
"""
from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUN = str(Path(sys.executable).with_name("flight-run"))


def _rtf(pythonpath: str, out: Path, name: str, args: argparse.Namespace) -> float:
    """One flight -> its real-time factor (from flight-run's summary line)."""
    env = {**os.environ, "PYTHONPATH": pythonpath}
    res = subprocess.run([RUN, args.scenario, "--out", str(out), "--name", name, "--set", f"duration={args.duration}",
                          "--compose", args.compose], capture_output=True, text=True, env=env, cwd=ROOT)
    m = re.search(r"real-time factor: ([0-9.]+)", res.stdout)
    if res.returncode != 0 or m is None:
        raise SystemExit(f"bench_versions: the flight {name} failed (exit {res.returncode}):\n{res.stdout[-2000:]}"
                         f"{res.stderr[-2000:]}")
    return float(m.group(1))


def _same_flight(a: Path, b: Path) -> bool:
    """Whether two bags hold the same commands, true states and estimates, bit for bit."""
    import numpy as np

    from flight_analysis.bag_reader import read_flight

    fa, fb = read_flight(a, only={"cmd", "truth", "state"}), read_flight(b, only={"cmd", "truth", "state"})
    return all(np.array_equal(getattr(fa, k).t, getattr(fb, k).t) and np.array_equal(getattr(fa, k).v, getattr(fb, k).v)
               for k in ("cmd", "truth", "state"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="HEAD", help="the commit to compare the working tree with (default HEAD: "
                                                   "what the uncommitted change costs)")
    ap.add_argument("--scenario", default="hover_square_adaptive_roll")
    ap.add_argument("--duration", type=float, default=12.0, help="sim s per flight")
    ap.add_argument("--pairs", type=int, default=4)
    ap.add_argument("--compose", default="all", choices=["all", "chain", "separate"])
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "base"
        subprocess.run(["git", "worktree", "add", "-q", "--detach", str(tree), args.base], cwd=ROOT, check=True)
        try:
            base_path = os.pathsep.join(str(p) for p in sorted((tree / "src").glob("*/")) if (p / "setup.py").is_file())
            base, here = [], []
            print(f"{args.scenario}, {args.duration:g} s, compose {args.compose}: {args.base} against the working tree")
            for k in range(args.pairs):
                # alternated, the base first in even pairs and second in odd ones: a drift of the
                # machine's speed within a pair favours neither
                order = (("base", base_path), ("here", "")) if k % 2 == 0 else (("here", ""), ("base", base_path))
                got = {who: _rtf(pp, Path(tmp) / "bags", f"{who}_{k}", args) for who, pp in order}
                base.append(got["base"])
                here.append(got["here"])
                print(f"pair {k + 1}: base {got['base']:.3f}x  here {got['here']:.3f}x  ratio {got['here'] / got['base']:.3f}")
            same = all(_same_flight(Path(tmp) / "bags" / f"base_{k}", Path(tmp) / "bags" / f"here_{k}")
                       for k in range(args.pairs))
            print(f"the same flight bit for bit (commands, truth, estimate) in every pair: {'yes' if same else 'NO'}")
            ratios = [h / b for h, b in zip(here, base)]
            print(f"median real-time factor: base {statistics.median(base):.3f}x, here {statistics.median(here):.3f}x; "
                  f"median of the pairs' ratios (here / base): {statistics.median(ratios):.3f} "
                  f"(range {min(ratios):.3f}-{max(ratios):.3f})")
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT, check=False)


if __name__ == "__main__":
    main()
