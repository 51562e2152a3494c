"""``flight-experiment``: fly the paper's experiments through the ROS 2 graph, resumably.

    flight-experiment list
    flight-experiment run hover_square [--out bags]     # or: waypoint_track, robustness, altitude, all
    flight-experiment run headline                      # the main job: G&CNet vs DFBC with the weight
    flight-experiment report all

Each flight is recorded to bags/<experiment>/<flight>; a flight whose summary exists is not
flown again, so an interrupted run continues where it stopped. ``run`` ends with the
experiment's report (flight_analysis.experiments).
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from .launcher import LaunchError, run_scenario
from .scenario import SCENARIO_DIR, ScenarioError, _deep_merge, load_scenario

EXPERIMENTS_FILE = SCENARIO_DIR.parent / "experiments.yaml"


@dataclass
class FlightSpec:
    """One flight of an experiment: name, scenario, overrides; sweep value if part of a sweep."""

    experiment: str
    name: str
    scenario: str
    overrides: dict
    sweep_param: str | None = None
    sweep_value: float | None = None


def load_experiments(path: Path = EXPERIMENTS_FILE) -> dict:
    """The experiments mapping, validated: every flight names a scenario; sweeps are complete."""
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{path}: malformed YAML: {exc}") from None
    exps = (data or {}).get("experiments")
    if not isinstance(exps, dict) or not exps:
        raise ScenarioError(f"{path}: key 'experiments' must map experiment names to their flights")
    for name, exp in exps.items():
        flights = (exp or {}).get("flights")
        if not isinstance(flights, dict) or not flights:
            raise ScenarioError(f"{path}: experiments.{name}.flights must map flight names to specs")
        for fname, spec in flights.items():
            key = f"experiments.{name}.flights.{fname}"
            if not isinstance(spec, dict) or "scenario" not in spec:
                raise ScenarioError(f"{path}: {key} needs a 'scenario'")
            sw = spec.get("sweep")
            if sw is not None and not all(k in sw for k in ("param", "start", "step", "max")):
                raise ScenarioError(f"{path}: {key}.sweep needs param, start, step and max")
    return exps


def sweep_values(sw: dict) -> list[float]:
    n = int(round((sw["max"] - sw["start"]) / sw["step"])) + 1
    return [round(sw["start"] + i * sw["step"], 6) for i in range(n)]


def flight_dir(out: Path, f: FlightSpec) -> Path:
    return out / f.experiment / f.name


def _done(out: Path, f: FlightSpec) -> dict | None:
    # not with_suffix: a sweep flight's name (dfbc_alpha_0.70) has a dot of its own
    p = out / f.experiment / f"{f.name}.run" / "summary.json"
    return json.loads(p.read_text()) if p.is_file() else None


def fly(f: FlightSpec, out: Path) -> dict:
    """Fly one flight unless its summary exists; returns the summary."""
    done = _done(out, f)
    if done is not None:
        return done
    bag = flight_dir(out, f)
    # an interrupted flight is flown again from the start: no bag, no logs of the old attempt
    shutil.rmtree(bag, ignore_errors=True)
    shutil.rmtree(bag.parent / f"{bag.name}.run", ignore_errors=True)
    overrides = f.overrides
    if f.sweep_param is not None:
        overrides = _deep_merge(overrides, {"controller": {"params": {f.sweep_param: f.sweep_value}}})
    scenario = load_scenario(f.scenario, overrides)
    res = run_scenario(scenario, bag.parent, bag.name)
    return res.summary


def run_experiment(name: str, exps: dict, out: Path) -> list[tuple[FlightSpec, dict]]:
    """Fly every flight of an experiment (sweeps until the first crash); prints progress."""
    exp = exps[name]
    results = []
    print(f"== {name}: {exp.get('description', '')}")
    for fname, spec in exp["flights"].items():
        base = dict(experiment=name, scenario=spec["scenario"], overrides=spec.get("set") or {})
        if "sweep" not in spec:
            flights = [FlightSpec(name=fname, **base)]
        else:
            sw = spec["sweep"]
            flights = [FlightSpec(name=f"{fname}_{sw['param']}_{v:.2f}", sweep_param=sw["param"], sweep_value=v, **base)
                       for v in sweep_values(sw)]
        for f in flights:
            t0 = time.monotonic()
            cached = _done(out, f) is not None
            try:
                s = fly(f, out)
            except LaunchError as exc:
                print(f"   {f.name}: FAILED to run: {exc}", file=sys.stderr)
                raise
            status = f"crash ({s['crash_reason']})" if s["crashed"] else "finished"
            print(f"   {f.name:28s} {status:18s} E = {s.get('energy', float('nan')):8.3f}  "
                  f"{'(recorded earlier)' if cached else f'{time.monotonic() - t0:6.1f} s wall'}")
            results.append((f, s))
            if f.sweep_param is not None and s["crashed"]:
                break  # the sweep ends at the first crash
    return results


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="flight-experiment", description=__doc__.splitlines()[0])
    ap.add_argument("action", choices=["list", "run", "report"])
    ap.add_argument("experiment", nargs="?", default="all")
    ap.add_argument("--out", default="bags", help="where the bags go (bags/<experiment>/<flight>)")
    ap.add_argument("--reports", default="reports", help="where reports go")
    ap.add_argument("--fresh", action="store_true", help="fly again even the flights recorded earlier")
    args = ap.parse_args(argv)
    try:
        exps = load_experiments()
    except ScenarioError as exc:
        print(f"flight-experiment: {exc}", file=sys.stderr)
        return 2
    if args.action == "list":
        for n, e in exps.items():
            print(f"{n:16s} {e.get('description', '')}")
        return 0
    # 'all' is the paper's experiments; the headline flights are a short subset of robustness
    names = [n for n in exps if n != "headline"] if args.experiment == "all" else [args.experiment]
    unknown = [n for n in names if n not in exps]
    if unknown:
        print(f"flight-experiment: unknown experiment(s) {unknown}; known: {list(exps)}", file=sys.stderr)
        return 2
    out, reports = Path(args.out), Path(args.reports)
    from flight_analysis.experiments import report_experiments

    t_all = time.monotonic()
    try:
        if args.action == "run":
            if args.fresh:
                for n in names:
                    shutil.rmtree(out / n, ignore_errors=True)
            for n in names:
                t0 = time.monotonic()
                run_experiment(n, exps, out)
                print(f"   {n}: {time.monotonic() - t0:.0f} s wall")
        path = report_experiments(names, exps, out, reports)
    except (LaunchError, ScenarioError) as exc:
        print(f"flight-experiment: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("flight-experiment: interrupted; finished flights are kept, run the same command to go on",
              file=sys.stderr)
        return 130
    for n in names:
        md = reports / f"{n}.md"
        if md.is_file():  # the experiment's table, as the report shows it
            print("\n" + "\n".join(line for line in md.read_text().splitlines() if line.startswith("|")))
    print(f"\nreports: {path} and {reports}/<experiment>.md with the plots beside them "
          f"({time.monotonic() - t_all:.0f} s wall in all)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
