"""``flight-analysis``: summaries and reports of recorded flight bags.

    flight-analysis summary BAG [BAG ...]
    flight-analysis report BAG [BAG ...] --out out/mine
    flight-analysis export BAG [--out DIR]        # a copy as one indexed MCAP file (another bag)
    flight-analysis repair BAG                    # a bag that did not finish (a crash): one file, in place

Exit status: 0 done; 1 a bag cannot be read (one line names it); 3 (summary) a bag is damaged
(segments missing, cut short or failing their checksum: the summary's GAP lines say what was lost)
or its flight ended early (``interrupted``): the figures printed cover only what the bag holds.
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
    e = sub.add_parser("export", help="copy a bag into one indexed MCAP file (for viewers that open one file)")
    e.add_argument("bag")
    e.add_argument("--out", default=None, help="new bag directory (default out/<bag name>_mcap)")
    f = sub.add_parser("repair", help="make a bag a crash left (segments, an open file) one indexed file, in place")
    f.add_argument("bag")
    args = ap.parse_args(argv)
    partial = False
    try:
        if args.cmd == "summary":
            for b in args.bags:
                sm = summarize_bag(b)
                partial |= bool(sm.get("gaps") or sm.get("interrupted"))
                print(json.dumps(sm, indent=2) if args.json else format_summary(sm) + "\n")
        elif args.cmd == "export":
            from pathlib import Path

            from .bag_export import export_mcap

            out = args.out or f"out/{Path(args.bag).resolve().name}_mcap"
            print(f"one-file MCAP: {export_mcap(args.bag, out, progress=True)} (open it in Foxglove or PlotJuggler; "
                  f"layout: docs/foxglove_layout.json)")
        elif args.cmd == "repair":
            from flight_analysis.bag_writer import merge_segments

            name = merge_segments(args.bag)
            print(f"{args.bag}: one file already, nothing to merge" if name is None else
                  f"{args.bag}: its segments merged into {name} (every message kept; metadata.yaml lists it alone)")
        else:
            print(f"report: {report(args.bags, args.out, args.title)}")
    except (FileNotFoundError, FileExistsError, ValueError, OSError) as exc:
        print(f"flight-analysis: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    if partial:
        print("flight-analysis: a bag above is damaged or its flight ended early (see its GAP / end lines)",
              file=sys.stderr)
        return 3
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
