"""gcnet-eval: closed-loop evaluation of an ONNX G&CNet on held-out initial states.

  gcnet-eval --model runs/hover_nominal/hover_nominal.onnx --data data/hover_nominal \\
             --out runs/eval/hover_nominal --n-min 1000

Held-out states: the test split of the shards the model was trained on plus all trajectories of
shards written later (the model's metadata names its shards), topped up to --n-min with fresh
states from the scenario's box (seed --seed), solved with the OCP and cached in --fresh-cache
(default <out>/fresh_<scenario>_seed<seed>.npz); --fresh 0 disables them. ``--solve-only`` only
fills that cache.
"""
from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
from pathlib import Path

import numpy as np

from gcnet_controller.policy import GcnetPolicy
from quad_model.params import DEFAULT_VEHICLE

from .core_install import training_command
from .scenario_info import manifest_vehicle
from .evaluate import (FRESH_SEED, HeldOut, assert_unseen, dataset_initial_states, evaluate, solve_fresh,
                       unsolved_draw_check, write_report)


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="gcnet-eval", description=__doc__.split("\n")[0])
    ap.add_argument("--model", help="ONNX model to evaluate")
    ap.add_argument("--data", help="the model's dataset folder (its test split is held out)")
    ap.add_argument("--held-out-data", nargs="*", default=[],
                    help="further datasets of the scenario the model never saw: all their trajectories "
                         "are held out (checked against every training set the model names)")
    ap.add_argument("--scenario", help="scenario name (default: the dataset manifest's)")
    ap.add_argument("--vehicle", default=None, help="the vehicle of fresh solves without --model or --data "
                                                  "(default: the model's, else the dataset's, else bebop)")
    ap.add_argument("--out", help="report folder")
    ap.add_argument("--n-min", type=int, default=1000, help="held-out states at least")
    ap.add_argument("--fresh", type=int, default=None,
                    help="fresh states to draw (default: enough to reach --n-min, +5%% for failures)")
    ap.add_argument("--fresh-cache", default=None, help=".npz cache of the solved fresh states")
    ap.add_argument("--seed", type=int, default=FRESH_SEED, help="seed of the fresh states")
    ap.add_argument("--ocp-n", type=int, default=100, help="collocation intervals of the fresh solves")
    ap.add_argument("--contrast", default=None,
                    help="nominal model flown under the same M_ext (adaptive hover)")
    ap.add_argument("--n-max", type=int, default=None,
                    help="evaluate at most this many held-out states (a seeded random subset)")
    ap.add_argument("--unsolved-draws", type=int, default=0,
                    help="also fly this many further uniform box draws (seed --seed + 1) without solving "
                         "them: a large-sample success rate (judged with the longest held-out optimal time)")
    ap.add_argument("--workers", type=int, default=2, help="local processes solving the fresh states")
    ap.add_argument("--scheduler", default=None, help="Dask scheduler (tcp://HOST:PORT) solving the fresh states")
    ap.add_argument("--solve-only", action="store_true", help="only solve and cache fresh states")
    return ap


@training_command("gcnet-eval")
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    command = "gcnet-eval " + " ".join(shlex.quote(a) for a in (argv if argv is not None else sys.argv[1:]))
    try:
        if args.unsolved_draws < 0:   # before any fresh solve, not after minutes of them
            raise ValueError(f"--unsolved-draws must be >= 0, got {args.unsolved_draws}")
        scenario = args.scenario
        test = None
        if args.data:
            manifest = json.loads((Path(args.data) / "manifest.json").read_text())
            scenario = scenario or manifest["scenario"]
            if manifest.get("seed") == args.seed:
                raise ValueError(f"--seed {args.seed} is the dataset's own seed; pick another")
            trained, extra = None, []
            if args.model:
                meta = GcnetPolicy.load(args.model).metadata
                if "dataset_shards" in meta:
                    trained = json.loads(meta["dataset_shards"]) or None
                extra = json.loads(meta.get("dataset_extra", "[]"))
            test = dataset_initial_states(args.data, "held-out" if trained else "test", trained)
        if scenario is None:
            raise ValueError("give --data or --scenario")
        others = []
        for d in args.held_out_data:
            m = json.loads((Path(d) / "manifest.json").read_text())
            if m.get("scenario") != scenario:
                raise ValueError(f"{d} holds scenario {m.get('scenario')!r}, not {scenario!r}")
            if args.data and m.get("target") != manifest.get("target"):
                # its optimal T and energy would belong to another problem
                raise ValueError(f"{d} was solved for the target {m.get('target')}, {args.data} for "
                                 f"{manifest.get('target')}")
            h = dataset_initial_states(d, "all")
            others.append(HeldOut(h.x0, h.T_opt, h.E_opt, np.full(len(h.x0), "other-dataset", dtype=object)))
        if others:
            test = HeldOut.concat([h for h in (test, *others) if h is not None])
        n_test = 0 if test is None else len(test)
        n_fresh = args.fresh if args.fresh is not None else max(0, int(np.ceil((args.n_min - n_test) * 1.02)))
        # fresh states are solved for the model's vehicle (else the dataset's, else --vehicle's)
        vehicle = (GcnetPolicy.load(args.model).vehicle[0] if args.model else
                   manifest_vehicle(manifest)[0] if args.data else args.vehicle)
        if args.vehicle is not None and vehicle != args.vehicle:
            raise ValueError(f"--vehicle {args.vehicle} is not the vehicle of the model or dataset ({vehicle})")
        cache = args.fresh_cache
        if cache is None and n_fresh:
            if not args.out:
                raise ValueError("give --out or --fresh-cache")
            of = "" if vehicle in (None, DEFAULT_VEHICLE) else f"_{vehicle}"   # (the Bebop's caches keep their names)
            cache = str(Path(args.out) / f"fresh_{scenario}{of}_seed{args.seed}.npz")
        fresh = solve_fresh(scenario, n_fresh, args.seed, args.ocp_n, cache,
                            log=lambda s: print(s, flush=True), vehicle=vehicle, workers=args.workers,
                            scheduler=args.scheduler) if n_fresh else None
        if args.solve_only:
            return 0
        if not (args.model and args.out):
            raise ValueError("give --model and --out (or --solve-only)")
        held = HeldOut.concat([h for h in (test, fresh) if h is not None])
        if args.data:
            n_train = assert_unseen(held, args.data, trained)
            # the further datasets the model was trained on (e.g. its near region), where present
            for e in extra:
                if Path(e["data_dir"]).is_dir() and Path(e["data_dir"]).resolve() != Path(args.data).resolve():
                    n_train += assert_unseen(held, e["data_dir"], e["shard_files"])
            print(f"{len(held)} held-out states ({n_test} from the dataset, {len(held) - n_test} fresh); "
                  f"none among the {n_train} training x0", flush=True)
        if args.n_max is not None and len(held) > args.n_max:
            pick = np.sort(np.random.default_rng(args.seed).choice(len(held), args.n_max, replace=False))
            held = HeldOut(held.x0[pick], held.T_opt[pick], held.E_opt[pick], held.source[pick])
            print(f"evaluating a random subset of {args.n_max}", flush=True)
        if len(held) < args.n_min:
            print(f"warning: only {len(held)} held-out states (< {args.n_min})", flush=True)
        results = evaluate(args.model, held, scenario, args.contrast)
        unsolved = None
        if args.unsolved_draws:
            unsolved = unsolved_draw_check(args.model, scenario, args.unsolved_draws,
                                           float(np.max(held.T_opt)), args.seed + 1)
        metrics = write_report(args.out, args.model, scenario, held, results, command, unsolved)
    except (ValueError, FileNotFoundError) as exc:
        print(f"gcnet-eval: error: {exc}", file=sys.stderr)
        return 2
    for label, s in metrics["conditions"].items():
        print(f"{label:45s} success {100 * s['success_fraction']:6.2f} %  crashes {s['crashes']:4d}  "
              f"energy/opt median {s['energy_ratio_median']:.4f}  arrival/T_opt {s['arrival_ratio_median']:.3f}")
    if "unsolved_draws" in metrics:
        u = metrics["unsolved_draws"]
        print(f"{'unsolved box draws':45s} success {100 * u['success_fraction']:6.2f} %  crashes {u['crashes']:4d}  "
              f"({u['n']} flown)")
    print(f"report: {Path(args.out) / 'report.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
