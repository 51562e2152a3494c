"""``flight-analysis``: summaries and reports of recorded flight bags.

    flight-analysis summary BAG [BAG ...]
    flight-analysis report BAG [BAG ...] --out out/mine
"""
from __future__ import annotations

import argparse
import json
import sys

from .flight_report import report
from .summary import format_summary, summarize_bag


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="flight-analysis", description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("summary", help="print the figures of each bag")
    s.add_argument("bags", nargs="+")
    s.add_argument("--json", action="store_true")
    r = sub.add_parser("report", help="Markdown report with plots of the given bags")
    r.add_argument("bags", nargs="+")
    r.add_argument("--out", default="out/flights", help="where the report and plots go (an ignored folder)")
    r.add_argument("--title", default="flight report")
    args = ap.parse_args(argv)
    try:
        if args.cmd == "summary":
            for b in args.bags:
                sm = summarize_bag(b)
                print(json.dumps(sm, indent=2) if args.json else format_summary(sm) + "\n")
        else:
            print(f"report: {report(args.bags, args.out, args.title)}")
    except (FileNotFoundError, ValueError) as exc:
        print(f"flight-analysis: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
