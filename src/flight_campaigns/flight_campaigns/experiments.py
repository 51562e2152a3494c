"""``flight-experiment``: fly the paper's experiments through the ROS 2 graph, resumably.

    flight-experiment list
    flight-experiment run hover_square [--out bags]     # or: waypoint_track, robustness, altitude, all
    flight-experiment run headline                      # the main job: G&CNet vs DFBC with the weight
    flight-experiment report all
    flight-experiment run all --jobs 2                  # two flights in the air at once (default: cores)

Each flight is recorded to bags/<experiment>/<flight>; a flight that ended by its scenario's own
rule (its duration, or a crash: ``flight_analysis.summary.ended_by_rule``) is not flown again,
so an interrupted run continues where it stopped. A flight that ended early (a node's death, a
storage fault, a signal) is marked failed, never reported, and flown again by the next ``run``
(which then exits 3 while any is left). ``run`` ends with the experiment's report
(flight_analysis.experiment_reports).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import yaml
from pydantic import BaseModel, ConfigDict, Field
from pydantic import Field as PydField

from quad_model.schema import Section, not_below, validate

from flight_analysis.summary import ended_by_rule

from flight_bringup.launcher import EXIT_BAD_INPUT, EXIT_FAILED, LaunchError, RunFailed, RunInterrupted, run_scenario
from flight_bringup.scenario import ScenarioError, _deep_merge, load_scenario
from flight_bringup.lifetime import pool_worker_dies_with
from . import CONFIG_DIR

EXPERIMENTS_FILE = CONFIG_DIR / "experiments.yaml"


@dataclass
class FlightSpec:
    """One flight of an experiment: name, scenario, overrides; sweep value if part of a sweep."""

    experiment: str
    name: str
    scenario: str
    overrides: dict
    sweep_param: str | None = None
    sweep_value: float | None = None


class Sweep(Section):
    """A flight repeated over a controller parameter until its first crash (or ``max``)."""

    param: str = Field(min_length=1, description="the controller parameter swept (controller.params)")
    start: float = Field(description="its first value")
    step: float = Field(gt=0.0, description="the step between values")
    max: float = Field(description="the last value at most")

    _order = not_below("max", "start")


class FlightEntry(Section):
    """One flight of an experiment: a scenario and the keys it overrides."""

    scenario: str = Field(min_length=1, description="a scenario name or YAML path")
    set: dict[str, Any] = Field({}, description="scenario keys deep-merged over the scenario")
    sweep: Sweep | None = Field(None, description="repeat over a controller parameter")


class Experiment(Section):
    """An experiment: its flights and what its report says of it."""

    description: str = Field("", description="one line for the report and flight-experiment list")
    gap: str | None = Field(None, description="the reality gap flown, as the report states it")
    flights: Annotated[dict[str, FlightEntry], PydField(min_length=1)] = Field(description="flight name -> flight")


class ExperimentsFile(BaseModel):
    """experiments.yaml: ``experiments`` plus any top-level YAML anchors the file defines."""

    model_config = ConfigDict(strict=True, extra="allow")
    experiments: Annotated[dict[str, Experiment], PydField(min_length=1)]


def load_experiments(path: Path = EXPERIMENTS_FILE) -> dict:
    """The experiments mapping, validated by the schema above, and every flight's scenario with its
    overrides (a sweep's first and last values) by the scenario schema, before anything flies."""
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{path}: malformed YAML: {' '.join(str(exc).split())}") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read: {exc.strerror}") from None
    exps = validate(ExperimentsFile, data, str(path), error=ScenarioError).model_dump()["experiments"]
    for name in exps:
        for stream in experiment_flights(name, exps):
            for f in {id(f): f for f in (stream[0], stream[-1])}.values():
                try:
                    load_scenario(f.scenario, flight_overrides(f))
                except ScenarioError as exc:
                    raise ScenarioError(f"{path}: experiments.{name}.flights.{f.name}: {exc}") from None
    return exps


def flight_overrides(f: FlightSpec) -> dict:
    """The scenario keys a flight overrides (its sweep value included)."""
    if f.sweep_param is None:
        return f.overrides
    return _deep_merge(f.overrides, {"controller": {"params": {f.sweep_param: f.sweep_value}}})


def sweep_values(sw: dict) -> list[float]:
    n = int(round((sw["max"] - sw["start"]) / sw["step"])) + 1
    return [round(sw["start"] + i * sw["step"], 6) for i in range(n)]


def flight_dir(out: Path, f: FlightSpec) -> Path:
    return out / f.experiment / f.name


def _done(out: Path, f: FlightSpec) -> dict | None:
    """The summary of the flight recorded earlier, if it ended by its scenario's rule (else None:
    not flown, or ended early, which is flown again)."""
    # not with_suffix: a sweep flight's name (dfbc_alpha_0.70) has a dot of its own
    p = out / f.experiment / f"{f.name}.run" / "summary.json"
    try:
        summary = json.loads(p.read_text()) if p.is_file() else None
    except (OSError, ValueError):
        return None   # half-written by a run that was stopped: flown again
    return summary if summary is not None and ended_by_rule(summary) else None


def failed(summary: dict) -> bool:
    """A flight that ended early: its summary says why in ``interrupted``."""
    return not ended_by_rule(summary)


def fly_spec(f: FlightSpec, out: Path, progress: bool = True) -> dict:
    """Fly one flight unless it was flown to its end before; returns the summary (of a failed
    flight too: ``failed(summary)``, ``summary["interrupted"]`` says why). A signal to this
    process (RunInterrupted) stops the flight and goes on up."""
    done = _done(out, f)
    if done is not None:
        return done
    bag = flight_dir(out, f)
    # an interrupted flight is flown again from the start: no bag, no logs of the old attempt
    _forget(out, f)
    scenario = load_scenario(f.scenario, flight_overrides(f))
    try:
        res = run_scenario(scenario, bag.parent, bag.name, progress=progress)
    except RunFailed as exc:
        return exc.result.summary
    return res.summary


def _forget(out: Path, f: FlightSpec) -> None:
    bag = flight_dir(out, f)
    shutil.rmtree(bag, ignore_errors=True)
    shutil.rmtree(bag.parent / f"{bag.name}.run", ignore_errors=True)


def experiment_flights(name: str, exps: dict) -> list[list[FlightSpec]]:
    """The flights of an experiment as streams: a lone flight, or a sweep's flights in order."""
    streams = []
    for fname, spec in exps[name]["flights"].items():
        base = dict(experiment=name, scenario=spec["scenario"], overrides=spec.get("set") or {})
        if spec.get("sweep") is None:
            streams.append([FlightSpec(name=fname, **base)])
        else:
            sw = spec["sweep"]
            streams.append([FlightSpec(name=f"{fname}_{sw['param']}_{v:.2f}", sweep_param=sw["param"],
                                       sweep_value=v, **base) for v in sweep_values(sw)])
    return streams


def _fly_quietly(f: FlightSpec, out: Path) -> tuple[dict, float]:
    t0 = time.monotonic()
    return fly_spec(f, out, progress=False), time.monotonic() - t0


def run_experiments(names: list[str], exps: dict, out: Path, jobs: int = 1) -> dict[str, list[tuple[FlightSpec, dict]]]:
    """Fly every flight of the experiments, ``jobs`` at a time (each in its own processes and ROS
    domain); a sweep goes on until its first crash. With jobs > 1 a sweep's next values fly while
    earlier ones are still in the air; those beyond the first crash are then dropped, bag and
    all, so the result is that of flying them one by one. Prints a line per flight as it lands."""
    import concurrent.futures as cf
    import multiprocessing as mp

    for n in names:
        print(f"== {n}: {exps[n].get('description', '')}")
    streams = [st for n in names for st in experiment_flights(n, exps)]
    results: dict[str, list[tuple[FlightSpec, dict]]] = {n: [] for n in names}
    # stream index -> index of its next flight to start, and of its first crash (None: none yet)
    nxt = [0] * len(streams)
    stop = [None] * len(streams)
    done: dict[tuple[int, int], dict] = {}
    failures: list[FlightSpec] = []

    def report(f: FlightSpec, s: dict, wall: float | None) -> None:
        if failed(s):
            print(f"   {f.experiment + '/' + f.name:40s} FAILED: interrupted: {s.get('interrupted')} (flown again by "
                  "the next run)", flush=True)
            return
        status = f"crash ({s['crash_reason']})" if s["crashed"] else "finished"
        print(f"   {f.experiment + '/' + f.name:40s} {status:18s} E(whole flight) = {s.get('energy', float('nan')):8.3f}  "
              f"{'(recorded earlier)' if wall is None else f'{wall:6.1f} s wall'}", flush=True)

    def settle(si: int, k: int, s: dict) -> None:
        if failed(s):
            # no result: a sweep cannot go on past it (the next run flies it again, and on from there)
            failures.append(streams[si][k])
            if stop[si] is None or k < stop[si]:
                stop[si] = k
            return
        done[(si, k)] = s
        if streams[si][k].sweep_param is not None and s["crashed"] and (stop[si] is None or k < stop[si]):
            stop[si] = k

    def next_flight() -> tuple[int, int] | None:
        for si, st in enumerate(streams):
            k = nxt[si]
            if k < len(st) and (stop[si] is None or k < stop[si]):
                nxt[si] += 1
                return si, k
        return None

    # flights recorded earlier first (instant), so that a resumed sweep knows where it stopped
    for si, st in enumerate(streams):
        while nxt[si] < len(st) and stop[si] is None and (s := _done(out, st[nxt[si]])) is not None:
            k = nxt[si]
            settle(si, k, s)
            report(st[k], s, None)
            nxt[si] += 1
    if jobs <= 1:
        while (job := next_flight()) is not None:
            si, k = job
            t0 = time.monotonic()
            s = fly_spec(streams[si][k], out)
            settle(si, k, s)
            report(streams[si][k], s, time.monotonic() - t0)
    else:
        with cf.ProcessPoolExecutor(jobs, mp_context=mp.get_context("spawn"), initializer=pool_worker_dies_with,
                                    initargs=(os.getpid(),)) as pool:
            running: dict[cf.Future, tuple[int, int]] = {}
            try:
                while True:
                    while len(running) < jobs and (job := next_flight()) is not None:
                        running[pool.submit(_fly_quietly, streams[job[0]][job[1]], out)] = job
                    if not running:
                        break
                    finished, _ = cf.wait(running, return_when=cf.FIRST_COMPLETED)
                    for fut in finished:
                        si, k = running.pop(fut)
                        s, wall = fut.result()
                        settle(si, k, s)
                        report(streams[si][k], s, wall)
            except BaseException:
                for fut in running:
                    fut.cancel()
                raise
    for si, st in enumerate(streams):
        for k, f in enumerate(st):
            if (si, k) not in done:
                continue
            if stop[si] is not None and k > stop[si]:
                _forget(out, f)  # flown ahead of the sweep's first crash (or failure): not part of the sweep
                continue
            results[f.experiment].append((f, done[(si, k)]))
    if failures:
        raise FlightsFailed(failures, results)
    return results


class FlightsFailed(RuntimeError):
    """Some flights ended early (``flights``); ``results``: those that did not, as run_experiments'."""

    def __init__(self, flights: list[FlightSpec], results: dict):
        names = ", ".join(f"{f.experiment}/{f.name}" for f in flights)
        super().__init__(f"{len(flights)} flight(s) ended early and are not reported: {names}; run the same "
                         "command to fly them again")
        self.flights, self.results = flights, results


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="flight-experiment", description=__doc__.splitlines()[0])
    ap.add_argument("action", choices=["list", "run", "report"])
    ap.add_argument("experiment", nargs="?", default="all")
    ap.add_argument("--out", default="bags", help="where the bags go (bags/<experiment>/<flight>)")
    ap.add_argument("--reports", default="out/reports",
                    help="where reports go (default out/reports; the committed ones: --reports reports)")
    ap.add_argument("--fresh", action="store_true", help="fly again even the flights recorded earlier")
    ap.add_argument("--experiments", type=Path, default=EXPERIMENTS_FILE,
                    help=f"the experiments file (default {EXPERIMENTS_FILE})")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                    help="flights in the air at once, each in its own processes and ROS domain "
                         "(default: the number of cores)")
    args = ap.parse_args(argv)
    try:
        exps = load_experiments(args.experiments)
    except ScenarioError as exc:
        print(f"flight-experiment: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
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
    from flight_analysis.experiment_reports import report_experiments

    t_all = time.monotonic()
    unfinished: FlightsFailed | None = None
    try:
        if args.action == "run":
            if args.fresh:
                for n in names:
                    shutil.rmtree(out / n, ignore_errors=True)
            t0 = time.monotonic()
            try:
                run_experiments(names, exps, out, max(1, args.jobs))
            except FlightsFailed as exc:
                unfinished = exc   # the report is made of the others; the exit status says so
            print(f"   flown in {time.monotonic() - t0:.0f} s wall ({max(1, args.jobs)} at a time)")
        from .verdicts import verdicts

        path, rebuilt = report_experiments(names, exps, out, reports, verdicts().claims)
    except (LaunchError, ScenarioError) as exc:
        print(f"flight-experiment: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt as exc:
        print("flight-experiment: interrupted; finished flights are kept, run the same command to go on",
              file=sys.stderr)
        return exc.exit_code if isinstance(exc, RunInterrupted) else 130
    for n in rebuilt:  # the tables rebuilt now, as the report shows them
        md = reports / f"{n}.md"
        print(f"\n{n} (rebuilt from {out / n}):\n" + "\n".join(line for line in md.read_text().splitlines()
                                                               if line.startswith("|")))
    kept = [n for n in names if n not in rebuilt]
    if kept:
        print(f"\nno bags under {out} for {', '.join(kept)}: their pages in {reports} (if any) are from an earlier report")
    print(f"\nreports: {path} and {reports}/<experiment>.md with the plots beside them "
          f"({time.monotonic() - t_all:.0f} s wall in all)")
    if unfinished is not None:
        print(f"flight-experiment: {unfinished}", file=sys.stderr)
        return EXIT_FAILED
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
