"""``gcnet-make``: from a vehicle file to a verified G&CNet in one resumable command.

    gcnet-make --vehicle crazyflie --task hover --variant nominal --budget-minutes 30 [--scheduler tcp://HOST:PORT]

What the pipeline page (docs/pipeline.md) does by hand, in order, each stage's output kept under
``--out`` (default ``runs/make/<vehicle>_<task>_<variant>``) and reused when the same command runs
again (an interrupted make goes on where it stopped; ``make.json`` records what is done):

1. datasets of energy-optimal trajectories for the vehicle: the box, and for hover its ``near``
   and ``rest`` regions (``gcnet-dataset generate``);
2. a first training on them (``gcnet-train``), exported to ONNX with the vehicle in its metadata;
3. on-policy rounds: fly the network from box draws, solve the OCP again where its flights fail,
   refine the network on everything (``gcnet-dataset onpolicy --start failures``), until the
   verdict passes or the next round would not end within the budget (its expected time: the last
   round's, else the plan's estimate; ``make.json`` says why the rounds stopped);
4. the verdict: closed-loop flights from fresh box draws that no dataset holds, each solved by the
   OCP for its optimal time and energy (``gcnet-eval``): it passes when the share that reaches and
   holds the target is at least ``--criterion`` and the median energy over the optimal one at most
   ``--energy-ratio``; the report, plots and metrics go to ``<out>/eval``;
5. with ``--ship NAME`` and a verdict that passed, the model goes into gcnet_controller/models
   with its model card (``gcnet-ship``).

The budget is split before anything runs (``plan``): the dataset sizes follow from the OCP's
solve rate on this machine (``--solves-per-s``, measured 8.8-10.6 at N = 100 on 2 cores), the
training minutes from what is left. Exit status: 0 the verdict passed, 1 it did not (the model and
its report are kept, and say so), 2 bad input, 130 interrupted (rerun to go on).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from .core_install import training_command
from .ocp_settings import DEFAULT_N

#: (task, variant) -> the training problem (config/scenarios.yaml)
PROBLEMS = {("hover", "nominal"): "hover_nominal", ("hover", "adaptive"): "hover_adaptive",
            ("waypoint", "adaptive"): "waypoint_adaptive"}
#: the regions of a task's box flown besides the box itself
REGIONS = {"hover": ("near", "rest"), "waypoint": ()}
#: solves a second at N = 100 on this project's 2-core machines (FINDINGS: 8.8-10.6 with 2 workers)
DEFAULT_SOLVES_PER_S = 9.0
#: the budget's shares: solving datasets (box, regions, on-policy), the fresh verdict states, training
SHARE_DATA, SHARE_ONPOLICY, SHARE_FRESH, SHARE_TRAIN = 0.40, 0.15, 0.10, 0.35
#: the on-policy datasets' samples enter every epoch this many times (gcnet-train --repeat)
ONPOLICY_REPEAT = 2
#: a refinement's learning rate over the first fit's
REFINE_LR_FACTOR = 0.5
#: on-policy states solve this many times slower than the box's random walks (the states where a
#: network goes wrong; measured on the Crazyflie's 30-min make: 1,817 in 16.4 min against 9.4 a second)
ONPOLICY_SLOWDOWN = 5.0
#: states a failing flight gives a round: its start and two it visited
ONPOLICY_PER_FLIGHT = 2


@dataclass(frozen=True)
class Plan:
    """Sizes of one make: trajectories of the box and of each region, on-policy flights a round
    (each gives its start and up to ``ONPOLICY_PER_FLIGHT`` visited states), rounds, fresh verdict
    states, N, training minutes of the first fit and of each round."""

    box: int
    regions: dict
    onpolicy_flights: int
    rounds: int
    fresh: int
    N: int
    first_fit_minutes: float
    round_minutes: float


def plan(budget_minutes: float, task: str, solves_per_s: float = DEFAULT_SOLVES_PER_S, N: int = DEFAULT_N,
         rounds: int = 2, fresh: int | None = None) -> Plan:
    """The sizes a budget affords (see the module docstring); ``fresh``: the verdict's states (default
    what its share affords, at most 1,000)."""
    if not budget_minutes > 0:
        raise ValueError(f"the budget must be positive minutes, got {budget_minutes}")
    solves = budget_minutes * 60.0 * solves_per_s * (DEFAULT_N / N)   # a solve costs ~N
    data = int(solves * SHARE_DATA)
    regions = REGIONS[task]
    box = max(20, int(data * (0.55 if regions else 1.0)))   # >= 20: two test trajectories at least
    per_region = {r: max(20, int(data * 0.45 / len(regions))) for r in regions}
    onpolicy = max(5, int(solves * SHARE_ONPOLICY / max(rounds, 1) / 2))
    fresh = fresh if fresh is not None else max(20, min(1000, int(solves * SHARE_FRESH)))
    train = budget_minutes * SHARE_TRAIN
    return Plan(box, per_region, onpolicy, rounds, fresh, N, train * 0.5, train * 0.5 / max(rounds, 1))


class Progress:
    """One line a stage: its name, the time spent, the budget left and an ETA from the plan's shares."""

    def __init__(self, budget_minutes: float, stages: int, log=print, spent_before: float = 0.0):
        self.t0, self.budget, self.stages, self.k, self.log = time.monotonic(), budget_minutes * 60.0, stages, 0, log
        self.before = spent_before

    @property
    def spent(self) -> float:
        """s of the make so far, its earlier (interrupted or finished) runs included."""
        return self.before + time.monotonic() - self.t0

    def stage(self, what: str) -> None:
        self.k += 1
        left = max(self.budget - self.spent, 0.0)
        self.log(f"[{self.k}/{self.stages} at most] {what}  ({self.spent / 60:.1f} min spent, {left / 60:.1f} min "
                 "of the budget left)")


def make(vehicle: str, task: str, variant: str, budget_minutes: float, out: str | os.PathLike,
         workers: int = 2, scheduler: str | None = None, criterion: float = 0.99, energy_ratio: float = 1.02,
         solves_per_s: float = DEFAULT_SOLVES_PER_S, N: int = DEFAULT_N, rounds: int = 2,
         fresh: int | None = None, log=lambda s: print(s, flush=True)) -> dict:
    """Make (or go on making) the network; -> the make record (``make.json``): the plan, each
    stage's output, the verdict (``passed``) with its figures."""
    from quad_model import load_params

    from .dataset import DatasetError, generate
    from .evaluate import FRESH_SEED, evaluate, solve_fresh, write_report
    from .export import export_onnx
    from .onpolicy_dataset import generate_onpolicy
    from .scenarios import load_ocp_scenario
    from .train import TrainConfig, load_training_data, train

    if (task, variant) not in PROBLEMS:
        raise ValueError(f"no training problem for task {task!r} and variant {variant!r}; "
                         f"known: {', '.join(f'{t} {v}' for t, v in PROBLEMS)}")
    if not 0 < criterion <= 1 or not energy_ratio >= 1:
        raise ValueError(f"criterion must be in (0, 1] and energy ratio >= 1, got {criterion}, {energy_ratio}")
    params = load_params(vehicle=vehicle)        # a misspelt vehicle: one line, before anything runs
    problem = PROBLEMS[(task, variant)]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    record_file = out / "make.json"
    rec = json.loads(record_file.read_text()) if record_file.is_file() else {}
    want = {"vehicle": vehicle, "vehicle_hash": params.content_hash, "problem": problem,
            "criterion": criterion, "energy_ratio": energy_ratio}
    if rec and rec.get("request") != want:
        raise ValueError(f"{out} holds a make of {rec.get('request')}; this one asks for {want}: use another --out")
    p = plan(budget_minutes, task, solves_per_s, N, rounds, fresh)
    rec = {"request": want, "plan": asdict(p), "budget_minutes": budget_minutes, **{k: v for k, v in rec.items()
                                                                                   if k not in ("request", "plan")}}
    done = rec.setdefault("stages", {})
    rec.pop("rounds_stopped", None)   # an earlier run's reason; this run decides again

    def save() -> None:
        rec["seconds_spent"] = round(progress.spent, 1)   # the budget counts every run of the make
        tmp = record_file.with_name(record_file.name + ".tmp")
        tmp.write_text(json.dumps(rec, indent=1))
        tmp.replace(record_file)

    progress = Progress(budget_minutes, 3 + len(p.regions) + 2 * p.rounds + 1, log, rec.get("seconds_spent", 0.0))
    save()
    gen = dict(workers=workers, N=p.N, progress=False, scheduler=scheduler)
    data_dirs = []
    for k, (region, count) in enumerate([("full", p.box), *p.regions.items()]):
        d = out / "data" / region
        data_dirs.append(d)
        if done.get(f"data_{region}", {}).get("count") == count:
            continue   # finished earlier: left as it is (its manifest's hash is what the training recorded)
        progress.stage(f"dataset {problem} {region}: {count} trajectories for {vehicle}")
        m = generate(load_ocp_scenario(problem, region=region, vehicle=vehicle), count, d, seed=k, **gen)
        done[f"data_{region}"] = {"dir": str(d), "converged": m["n_success"], "count": m["count"]}
        save()

    def fit(run: Path, dirs: list[Path], minutes: float, init: Path | None) -> Path:
        model = run / f"{problem}.onnx"
        if done.get(f"train_{run.name}", {}).get("model") == str(model) and model.is_file():
            return model   # finished earlier
        # the on-policy sets weigh double: they hold the states where the network went wrong
        data = load_training_data(dirs, repeat=[ONPOLICY_REPEAT if d.name.startswith("onpolicy") else 1
                                                for d in dirs])
        # nothing else runs beside a make's training: it takes the workers' cores; a refinement
        # starts at half the first fit's rate (it starts near a minimum: the full rate undoes it)
        cfg = TrainConfig(max_minutes=max(minutes, 0.02), init_from=str(init) if init else None,
                          threads=max(1, min(workers, os.cpu_count() or 1)),
                          lr=TrainConfig.lr * (REFINE_LR_FACTOR if init else 1.0))
        train(data, run, cfg, log=lambda s: None)
        export_onnx(run, model)
        return model

    run = out / "runs" / "r0"
    progress.stage(f"training on {len(data_dirs)} datasets ({p.first_fit_minutes:.1f} min)")
    model = fit(run, data_dirs, p.first_fit_minutes, None)
    done["train_r0"] = {"run": str(run), "model": str(model)}
    save()

    progress.stage(f"fresh verdict states: {p.fresh} box draws solved for their optimum")
    fresh_held = solve_fresh(problem, p.fresh, FRESH_SEED, p.N, out / "fresh.npz", log=lambda s: None,
                             vehicle=vehicle, workers=workers, scheduler=scheduler)
    done["fresh"] = {"file": str(out / "fresh.npz"), "solved": len(fresh_held)}
    save()

    def verdict(model_path: Path) -> dict:
        results = evaluate(model_path, fresh_held, problem)
        first = next(iter(results.values())).summary()
        n, k = first["n"], round(first["success_fraction"] * first["n"])
        return {"model": str(model_path), "n": n, "success": k, "success_fraction": first["success_fraction"],
                "energy_ratio_median": first["energy_ratio_median"], "crashes": first["crashes"],
                "passed": bool(first["success_fraction"] >= criterion
                               and first["energy_ratio_median"] <= energy_ratio), "results": results}

    v = verdict(model)
    # what a round costs: the last one's measured time, else the plan's estimate
    round_s = (p.onpolicy_flights * (ONPOLICY_PER_FLIGHT + 1) / (solves_per_s / ONPOLICY_SLOWDOWN)
               + p.round_minutes * 60.0)
    for r in range(1, p.rounds + 1):
        if v["passed"]:
            break
        op = out / "data" / f"onpolicy{r}"
        if "skipped" in done.get(f"onpolicy{r}", {}):
            break
        left = budget_minutes * 60.0 - progress.spent
        if f"onpolicy{r}" not in done and round_s > left:
            # a round is begun only when it can end within the budget (a begun one is finished)
            rec["rounds_stopped"] = (f"round {r} not begun: it would take ~{round_s / 60:.1f} min, "
                                     f"{max(left, 0) / 60:.1f} min of the budget left")
            log(rec["rounds_stopped"])
            break
        t_round = progress.spent
        if f"onpolicy{r}" not in done:
            progress.stage(f"on-policy round {r}: {p.onpolicy_flights} failing flights of {model.parent.name}, "
                           "solved again")
            try:
                generate_onpolicy(model, data_dirs[0], p.onpolicy_flights, ONPOLICY_PER_FLIGHT, op, workers=workers,
                                  seed=100 + r, N=p.N, progress=False, start="failures",
                                  candidates=20 * p.onpolicy_flights, log=lambda s: None)
            except DatasetError as exc:
                if "none of the" not in str(exc):
                    raise
                done[f"onpolicy{r}"] = {"skipped": str(exc)}   # no failing flight left to learn from
                save()
                break
            done[f"onpolicy{r}"] = {"dir": str(op)}
            save()
        data_dirs.append(op)
        run = out / "runs" / f"r{r}"
        progress.stage(f"refining on {len(data_dirs)} datasets ({p.round_minutes:.1f} min)")
        model = fit(run, data_dirs, p.round_minutes, out / "runs" / f"r{r - 1}")
        measured = done.get(f"train_r{r}", {}).get("round_s")   # an earlier run's, when it finished the round
        v = verdict(model)
        round_s = measured if measured is not None else round(progress.spent - t_round, 1)
        done[f"train_r{r}"] = {"run": str(run), "model": str(model), "round_s": round_s}
        save()
    progress.stage(f"verdict of {model}")
    results = v.pop("results")
    write_report(out / "eval", model, problem, fresh_held, results, command=f"gcnet-make ({out})")
    rec["verdict"] = {**v, "criterion": criterion, "energy_ratio_max": energy_ratio,
                      "run": str(model.parent), "eval": str(out / "eval"),
                      "minutes": round(progress.spent / 60.0, 2)}
    save()
    return rec


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="gcnet-make", description="from a vehicle file to a verified G&CNet, resumable "
                                                                "(datasets, training, on-policy rounds, verdict, ship)")
    ap.add_argument("--vehicle", required=True, help="a shipped vehicle file's name (quad_model config/vehicles)")
    ap.add_argument("--task", required=True, choices=sorted({t for t, _ in PROBLEMS}))
    ap.add_argument("--variant", required=True, choices=sorted({v for _, v in PROBLEMS}))
    ap.add_argument("--budget-minutes", required=True, type=float, help="wall minutes for the whole make")
    ap.add_argument("--out", default=None, help="where every stage's output goes (default runs/make/<vehicle>_<task>_<variant>)")
    ap.add_argument("--scheduler", default=None, help="Dask scheduler address for the OCP solves (tcp://HOST:PORT)")
    ap.add_argument("--workers", type=int, default=2, help="local solver processes (default 2)")
    ap.add_argument("--criterion", type=float, default=0.99, help="share of fresh draws that must reach and hold")
    ap.add_argument("--energy-ratio", type=float, default=1.02, help="largest median energy over the optimal one")
    ap.add_argument("--solves-per-s", type=float, default=DEFAULT_SOLVES_PER_S,
                    help=f"this machine's OCP solves a second at N = {DEFAULT_N} (sizes the datasets)")
    ap.add_argument("--N", type=int, default=DEFAULT_N, help=f"collocation intervals (default {DEFAULT_N})")
    ap.add_argument("--rounds", type=int, default=2, help="on-policy rounds at most")
    ap.add_argument("--fresh", type=int, default=None, help="fresh verdict states (default: what the budget affords, <= 1000)")
    ap.add_argument("--ship", default=None, help="on a passed verdict, ship the model under this name")
    return ap


@training_command("gcnet-make")
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    out = args.out or f"runs/make/{args.vehicle}_{args.task}_{args.variant}"
    try:
        rec = make(args.vehicle, args.task, args.variant, args.budget_minutes, out, args.workers, args.scheduler,
                   args.criterion, args.energy_ratio, args.solves_per_s, args.N, args.rounds, args.fresh)
    except KeyboardInterrupt:
        print(f"gcnet-make: interrupted; every finished stage is kept in {out}: run the same command to go on",
              file=sys.stderr)
        return 130
    except (ValueError, FileNotFoundError, OSError) as exc:
        print(f"gcnet-make: error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    v = rec["verdict"]
    said = (f"{v['success']} of {v['n']} fresh draws reach and hold ({100 * v['success_fraction']:.1f} %, criterion "
            f"{100 * v['criterion']:g} %), median energy {v['energy_ratio_median']:.3f} of the optimum (at most "
            f"{v['energy_ratio_max']:g}), in {v['minutes']:.1f} min; report: {v['eval']}/report.md")
    if not v["passed"]:
        print(f"gcnet-make: NOT VERIFIED: {said}; model kept in {v['run']}", file=sys.stderr)
        return 1
    print(f"gcnet-make: verified: {said}; model: {v['model']}")
    if args.ship:
        from .model_card import main as ship

        return ship(["--name", args.ship, "--run", v["run"], "--eval", v["eval"]])
    return 0


if __name__ == "__main__":
    sys.exit(main())
