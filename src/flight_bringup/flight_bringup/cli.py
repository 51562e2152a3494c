"""``flight-run SCENARIO``: fly one scenario through the ROS 2 graph, record it, print its summary.

    flight-run hover_square                      # a scenario of config/scenarios
    flight-run my_flight.yaml --out bags --name test1
    flight-run hover_square --set duration=8 --set seed=3
"""
from __future__ import annotations

import argparse
import json
import sys

import yaml

from flight_analysis.summary import format_summary

from .launcher import LaunchError, run_scenario
from .scenario import ARRANGEMENTS, SCENARIO_DIR, ScenarioError, load_scenario


def _overrides(pairs: list[str]) -> dict:
    out = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise ScenarioError(f"--set needs KEY=VALUE, got {pair!r}")
        out[key] = yaml.safe_load(value)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="flight-run", description=__doc__.splitlines()[0])
    ap.add_argument("scenario", nargs="?", help=f"scenario name (in {SCENARIO_DIR}) or YAML path")
    ap.add_argument("--out", default="bags", help="directory for the bag and the run's logs")
    ap.add_argument("--name", default=None, help="run name (default: scenario name + time)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a top-level scenario key (YAML value)")
    ap.add_argument("--compose", choices=ARRANGEMENTS, default=None,
                    help="process arrangement: all nodes in one container (default), the tick chain in one "
                         "container and the recorder apart, or one process per node")
    ap.add_argument("--json", action="store_true", help="print the summary as JSON")
    ap.add_argument("--list", action="store_true", help="list the scenarios and exit")
    args = ap.parse_args(argv)
    if args.list or not args.scenario:
        for f in sorted(SCENARIO_DIR.glob("*.yaml")):
            desc = (yaml.safe_load(f.read_text()) or {}).get("description", "")
            print(f"{f.stem:32s} {desc}")
        return 0 if args.list else 2
    try:
        scenario = load_scenario(args.scenario, _overrides(args.set))
        result = run_scenario(scenario, args.out, args.name, compose=args.compose)
    except (ScenarioError, LaunchError) as exc:
        print(f"flight-run: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"flight-run: interrupted; the graph is stopped and the bag under {args.out} stays readable",
              file=sys.stderr)
        return 130
    print(json.dumps(result.summary, indent=2) if args.json else format_summary(result.summary))
    print(f"logs and parameters: {result.run_dir}")
    return 1 if result.summary["crashed"] else 0


if __name__ == "__main__":
    raise SystemExit(main())
