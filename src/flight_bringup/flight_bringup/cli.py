"""``flight-run SCENARIO``: fly one scenario through the ROS 2 graph, record it, print its summary.

    flight-run hover_square                      # a scenario of config/scenarios
    flight-run my_flight.yaml --out bags --name test1
    flight-run hover_square --set duration=8 --set seed=3
    flight-run hover_square --live               # and watch it in Foxglove at ws://127.0.0.1:8765
"""
from __future__ import annotations

import argparse
import json
import sys

import yaml

from flight_analysis.summary import format_summary

from . import live_sink
from .launcher import EXIT_BAD_INPUT, EXIT_CRASHED, EXIT_FINISHED, LaunchError, RunFailed, RunInterrupted, run_scenario
from .scenario import ARRANGEMENTS, SCENARIO_DIR, ScenarioError, load_scenario

EXIT_CODES = """exit status:
  0    the flight ended by its scenario's rule (its duration flown) without a crash
  1    the flight ended by its scenario's rule with a crash
  2    bad input, refused before anything flew: the scenario or --set, the output directory, a
       run name already taken, a --live port in use
  3    the run failed or ended early: a node's death (on_death: end), a process of the run
       killed or stopped by a signal, the bag writer's death or a storage fault (full disk,
       file-size limit, I/O error), the graph not coming up, the wall-time limit
  130  flight-run itself got SIGINT (Ctrl-C); 143: SIGTERM (128 + the signal's number)
an early end keeps the bag readable to its last written tick, with an end event saying
"interrupted: <reason>", and the summary says so"""


def _overrides(pairs: list[str]) -> dict:
    out = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise ScenarioError(f"--set needs KEY=VALUE, got {pair!r}")
        out[key] = yaml.safe_load(value)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="flight-run", description=__doc__.splitlines()[0], epilog=EXIT_CODES,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenario", nargs="?", help=f"scenario name (in {SCENARIO_DIR}) or YAML path")
    ap.add_argument("--out", default="bags", help="directory for the bag and the run's logs")
    ap.add_argument("--name", default=None, help="run name (default: scenario name + time)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a top-level scenario key (YAML value)")
    ap.add_argument("--compose", choices=ARRANGEMENTS, default=None,
                    help="process arrangement: all nodes in one container (default), the tick chain in one "
                         "container and the recorder apart, or one process per node")
    ap.add_argument("--live", nargs="?", type=int, const=live_sink.DEFAULT_PORT, default=None, metavar="PORT",
                    help=f"stream the flight as it flies to Foxglove (WebSocket, ws://127.0.0.1:PORT, default "
                         f"{live_sink.DEFAULT_PORT}; in Foxglove: Open connection); best-effort, off the tick's path")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON")
    ap.add_argument("--list", action="store_true", help="list the scenarios and exit")
    args = ap.parse_args(argv)
    if args.list or not args.scenario:
        for f in sorted(SCENARIO_DIR.glob("*.yaml")):
            desc = (yaml.safe_load(f.read_text()) or {}).get("description", "")
            print(f"{f.stem:32s} {desc}")
        return 0 if args.list else EXIT_BAD_INPUT
    try:
        scenario = load_scenario(args.scenario, _overrides(args.set))
    except ScenarioError as exc:
        print(f"flight-run: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT

    overrides = None
    if args.live is not None:
        if not 0 < args.live < 65536:
            print(f"flight-run: --live {args.live} is not a port (1..65535)", file=sys.stderr)
            return EXIT_BAD_INPUT
        if live_sink.port_in_use(args.live):   # refused before anything starts (the recorder checks again)
            print(f"flight-run: {live_sink.in_use_line(args.live)}", file=sys.stderr)
            return EXIT_BAD_INPUT
        overrides = {"recorder": {"live_port": args.live}}
        print(live_sink.banner(args.live), file=sys.stderr)

    def show(result) -> None:
        print(json.dumps(result.summary, indent=2) if args.json else format_summary(result.summary))
        print(f"logs and parameters: {result.run_dir}")

    try:
        result = run_scenario(scenario, args.out, args.name, compose=args.compose, param_overrides=overrides)
    except ScenarioError as exc:   # e.g. a model that does not fit the scenario, found at start
        print(f"flight-run: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except RunFailed as exc:
        show(exc.result)
        print(f"flight-run: {exc}", file=sys.stderr)
        return exc.exit_code
    except LaunchError as exc:
        print(f"flight-run: {exc}", file=sys.stderr)
        return exc.exit_code
    except RunInterrupted as exc:
        if exc.result is not None:
            show(exc.result)
        bag = exc.result.bag if exc.result is not None else None
        where = (f"; the bag {bag} reads to its last tick" if bag is not None and (bag / "metadata.yaml").is_file()
                 else "; nothing was recorded")
        print(f"flight-run: interrupted by {exc}: the graph is stopped{where}", file=sys.stderr)
        return exc.exit_code
    show(result)
    return EXIT_CRASHED if result.summary["crashed"] else EXIT_FINISHED


if __name__ == "__main__":
    raise SystemExit(main())
