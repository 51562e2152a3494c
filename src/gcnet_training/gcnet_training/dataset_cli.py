"""``gcnet-dataset``: generate, validate and summarize datasets of energy-optimal trajectories.

    gcnet-dataset generate --scenario hover_adaptive --count 100000 --out data/hover_adaptive \\
        [--region near] [--workers 2] [--seed 0] [--N 100] [--shard-size 500] [--scheduler tcp://host:8786]
    gcnet-dataset onpolicy --model runs/waypoint_adaptive/waypoint_adaptive.onnx \\
        --from data/waypoint_adaptive --flights 2000 --per-flight 2 --out data/waypoint_adaptive_onpolicy \\
        [--start box | --start failures --candidates 20000]
    gcnet-dataset validate data/hover_adaptive [--sample 20] [--factor 2]
    gcnet-dataset summary data/hover_adaptive [--plots out/hover_adaptive]

Rerunning ``generate`` with the same arguments continues an interrupted run.
"""
from __future__ import annotations

import argparse
import json
import sys

from .core_install import training_command
from .dataset import DEFAULT_SHARD_SIZE, DEFAULT_WALK_STEP, DatasetError, generate
from .ocp_settings import DEFAULT_N
from .scenarios import FULL_REGION, OcpScenarioError, load_ocp_scenario


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="gcnet-dataset", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="command", required=True)
    g = sub.add_parser("generate", help="generate or continue a dataset")
    g.add_argument("--scenario", required=True, help="hover_nominal, hover_adaptive or waypoint_adaptive")
    g.add_argument("--region", default=FULL_REGION,
                   help="sampling region of the scenario (default: the full box; 'near': around the target)")
    g.add_argument("--vehicle", default=None, help="the vehicle to solve for: a shipped vehicle file's name "
                                                  "(default: bebop); the manifest records it, training reads it")
    g.add_argument("--count", required=True, type=int, help="number of trajectories")
    g.add_argument("--out", required=True, help="dataset directory (created; an existing one is continued)")
    g.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    g.add_argument("--seed", type=int, default=0, help="seed of the sampling walks and of the split")
    g.add_argument("--N", type=int, default=DEFAULT_N, help=f"collocation intervals (default {DEFAULT_N})")
    g.add_argument("--shard-size", type=int, default=DEFAULT_SHARD_SIZE, help="trajectories per shard")
    g.add_argument("--walk-step", type=float, default=DEFAULT_WALK_STEP,
                   help="random-walk step in box widths (default %(default)s)")
    g.add_argument("--scheduler", default=None, help="Dask scheduler address; default: local processes")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    o = sub.add_parser("onpolicy", help="solve the OCP from states a network's closed-loop flights visit")
    o.add_argument("--model", required=True, help="ONNX G&CNet whose flights give the initial states")
    o.add_argument("--from", dest="source", required=True,
                   help="dataset whose training-split initial states the flights start from")
    o.add_argument("--flights", required=True, type=int, help="flights (a seeded subset of those states)")
    o.add_argument("--start", choices=("train", "box", "failures"), default="train",
                   help="where the flights start: training states of --from (default), fresh uniform "
                        "draws from the scenario's box (solved too; flown for --from's longest optimal "
                        "time), or those of --candidates box draws whose flights fail")
    o.add_argument("--candidates", type=int, default=None,
                   help="--start failures: box draws flown to find the failing ones (default 20 x --flights)")
    o.add_argument("--per-flight", type=int, default=2, help="states drawn from each flight (default 2)")
    o.add_argument("--out", required=True, help="dataset directory (created; an existing one is continued)")
    o.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    o.add_argument("--seed", type=int, default=0, help="seed of the flight subset, the draws and the split")
    o.add_argument("--N", type=int, default=DEFAULT_N, help=f"collocation intervals (default {DEFAULT_N})")
    o.add_argument("--shard-size", type=int, default=DEFAULT_SHARD_SIZE, help="trajectories per shard")
    o.add_argument("--no-progress", action="store_true", help="no progress bar")
    v = sub.add_parser("validate", help="re-solve a sample at a finer N; check terminal conditions")
    v.add_argument("path")
    v.add_argument("--sample", type=int, default=20, help="trajectories to re-solve (default 20)")
    v.add_argument("--factor", type=int, default=2, help="finer grid: factor * N (default 2)")
    v.add_argument("--tol", type=float, default=1e-6, help="terminal residual tolerance")
    v.add_argument("--json", action="store_true", help="print the report as JSON")
    s = sub.add_parser("summary", help="statistics and PNG plots of a dataset")
    s.add_argument("path")
    s.add_argument("--plots", default=None, help="directory for PNGs (default <path>/summary)")
    s.add_argument("--json", action="store_true", help="print the statistics as JSON")
    return ap


@training_command("gcnet-dataset")
def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        if args.command == "generate":
            try:
                scenario = load_ocp_scenario(args.scenario, region=args.region, vehicle=args.vehicle)
            except OcpScenarioError as exc:
                raise DatasetError(str(exc)) from None
            m = generate(scenario, args.count, args.out, workers=args.workers, seed=args.seed, N=args.N,
                         shard_size=args.shard_size, walk_step=args.walk_step, scheduler=args.scheduler,
                         progress=not args.no_progress)
            print(f"{args.out}: {m['n_done']}/{m['count']} trajectories, {m['n_success']} converged"
                  f" ({100.0 * m['n_success'] / max(m['n_done'], 1):.2f}%)")
            return 0
        if args.command == "onpolicy":
            from .onpolicy_dataset import generate_onpolicy

            m = generate_onpolicy(args.model, args.source, args.flights, args.per_flight, args.out,
                                  workers=args.workers, seed=args.seed, N=args.N, shard_size=args.shard_size,
                                  progress=not args.no_progress, start=args.start,
                                  candidates=args.candidates,
                                  log=lambda s: print(s, flush=True))
            print(f"{args.out}: {m['n_done']}/{m['count']} trajectories, {m['n_success']} converged"
                  f" ({100.0 * m['n_success'] / max(m['n_done'], 1):.2f}%)")
            return 0
        if args.command == "validate":
            from .validation import validate_dataset

            report = validate_dataset(args.path, sample=args.sample, factor=args.factor, tol=args.tol)
            print(json.dumps(report, indent=1) if args.json else report["text"])
            return 0 if report["passed"] else 1
        if args.command == "summary":
            from .validation import summarize_dataset

            report = summarize_dataset(args.path, args.plots)
            print(json.dumps(report, indent=1) if args.json else report["text"])
            return 0
    except (DatasetError, OcpScenarioError, ValueError) as exc:
        print(f"gcnet-dataset: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("gcnet-dataset: interrupted; rerun the same command to continue", file=sys.stderr)
        return 130
    return 2


if __name__ == "__main__":
    sys.exit(main())
