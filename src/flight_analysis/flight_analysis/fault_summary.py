"""What a flight's faults did, from its recorded events: each fault with the failsafe it caused (how
many control periods after the fault) and the recovery; node deaths and respawns; the commands
the plant refused.

Event sources (flight/events): ``fault`` (by the node that applied it: the publisher of a topic
fault, the launcher for a process fault, the rogue commander), ``failsafe`` /
``failsafe_cleared``, ``degraded`` / ``degraded_cleared`` (controller), ``commander_lost`` / ``commander_back`` and the ``end``
counts (plant), ``node_died`` / ``respawned`` (launcher).
"""
from __future__ import annotations

from quad_model.faults import Fault

#: s, a failsafe later than this after a fault's end is not counted as the fault's doing
ATTRIBUTION_WINDOW = 0.5


def fault_summary(events: list[dict], control_period: float = 0.002) -> dict | None:
    """-> {"faults": [...], "failsafes": n, "node_deaths": [...], "respawns": [...], "refused_cmds": {...},
    "commander_lost": n} or None for a flight without faults, failsafes or deaths. Per fault:
    index, label, at, duration, first_failsafe_t, failsafe_after_periods (ticks from the fault
    to the first failsafe; 0: the faulted tick itself was answered by the failsafe), recovered_t
    (the first failsafe_cleared or commander_back after it), by, and for a rogue the commands it
    sent."""
    faults: dict[int, dict] = {}
    for e in events:
        if e.get("event") != "fault" or e.get("index") is None:
            continue
        i = int(e["index"])
        if i not in faults:  # a freeze or starvation has a start and an end record: keep the first
            faults[i] = {"index": i, "label": Fault.from_event({"index": i, "at": e.get("t", 0.0), **e}).label(),
                         "fault": e.get("fault"), "at": e.get("at", e.get("t")),
                         "duration": e.get("duration", 0.0), "by": e.get("by")}
    for e in events:  # what a fault's injector reports at its end (the rogue: commands sent)
        if e.get("event") == "fault_end" and e.get("index") in faults and "sent" in e:
            faults[e["index"]]["sent"] = e["sent"]
    failsafes = [e for e in events if e.get("event") == "failsafe"]
    degraded = [e for e in events if e.get("event") == "degraded"]
    recoveries = [e for e in events if e.get("event") in ("failsafe_cleared", "commander_back", "degraded_cleared")]
    lost = [e for e in events if e.get("event") == "commander_lost"]
    deaths = [{k: e.get(k) for k in ("node", "t", "exit_code", "policy")} for e in events
              if e.get("event") == "node_died"]
    respawns = [{k: e.get(k) for k in ("node", "t", "respawn", "outage_wall_s")} for e in events
                if e.get("event") == "respawned"]
    if not (faults or failsafes or deaths):
        return None
    # each failsafe (or lost commander) is the doing of the latest fault begun before it
    spans = sorted((float(f["at"]), float(f["at"]) + float(f["duration"] or 0.0), i) for i, f in faults.items())
    caused: dict[int, list[float]] = {i: [] for i in faults}
    for e in failsafes + lost + degraded:
        cause = [i for at, end, i in spans if at - 1e-9 <= e["t"] <= end + ATTRIBUTION_WINDOW]
        if cause:
            caused[cause[-1]].append(e["t"])
    for i, f in faults.items():
        first = min(caused[i], default=None)
        f["first_failsafe_t"] = first
        f["failsafe_after_periods"] = None if first is None else round((first - float(f["at"])) / control_period)
        rec = [e["t"] for e in recoveries if first is not None and e["t"] >= first]
        f["recovered_t"] = min(rec) if rec else None
    end_ev = next((e for e in events if e.get("event") == "end"), {})
    return {"faults": [faults[i] for i in sorted(faults)], "failsafes": len(failsafes), "degraded": len(degraded),
            "commander_lost": len(lost), "node_deaths": deaths, "respawns": respawns,
            "refused_cmds": {"foreign": end_ev.get("foreign_cmds"), "out_of_tick": end_ev.get("out_of_tick_cmds"),
                             "malformed": end_ev.get("rejected_cmds")}}


def format_faults(fs: dict) -> list[str]:
    """Human-readable lines of a fault summary."""
    lines = []
    for f in fs["faults"]:
        fired = ("no failsafe" if f["first_failsafe_t"] is None else
                 f"failsafe at {f['first_failsafe_t']:.3f} s (+{f['failsafe_after_periods']} periods)"
                 + (f", recovered at {f['recovered_t']:.3f} s" if f["recovered_t"] is not None else ", not recovered"))
        lines.append(f"fault {f['index']}: {f['label']} at {f['at']:g} s for {f['duration']:g} s: {fired}")
    for d in fs["node_deaths"]:
        lines.append(f"node {d['node']} died at {d['t']:.3f} s (exit code {d['exit_code']}, policy {d['policy']})")
    for r in fs["respawns"]:
        lines.append(f"node {r['node']} back (respawn {r['respawn']}) after {r['outage_wall_s']} s of wall time")
    rc = fs["refused_cmds"]
    lines.append(f"failsafes: {fs['failsafes']}; rotor_cmd refused: {rc['foreign']} foreign, {rc['out_of_tick']} "
                 f"outside their tick, {rc['malformed']} malformed")
    return lines
