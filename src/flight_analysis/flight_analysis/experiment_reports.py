"""Reports of the paper's experiments from their bags: figures, tables, and the claims table.

Reads bags/<experiment>/<flight> (flown by ``flight-experiment run``) and writes
reports/<experiment>.md with PNGs, plus reports/README.md, the claims table.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from . import plots
from .bag_reader import Flight, read_flight
from .metrics import energy_curve, gate_passes, hover_legs, lap_times, saturation
from .summary import ended_by_rule, normalized_commands, normalized_speeds


def _flights(out: Path, experiment: str) -> dict[str, tuple[Flight, dict]]:
    """Every recorded flight of an experiment that ended by its scenario's rule, by flight name
    (sorted): an interrupted flight (its summary says so) is no result and never in a report."""
    found = {}
    base = out / experiment
    if not base.is_dir():
        return found
    for run in sorted(base.glob("*.run")):
        summ = run / "summary.json"
        bag = run.with_suffix("")
        if summ.is_file() and bag.is_dir():
            summary = json.loads(summ.read_text())
            if ended_by_rule(summary):
                found[bag.name] = (read_flight(bag, only={"truth", "cmd", "rotors"}), summary)
    return found


def _corners(flight: Flight) -> np.ndarray | None:
    """The waypoints of a flight, from its controller's target events (in order of first use)."""
    seen = {}
    for e in flight.events:
        if e.get("event") == "target" and "index" in e:
            seen.setdefault(e["index"], e["position"])
    return np.array([seen[k] for k in sorted(seen)]) if seen else None


def _switches(flight: Flight) -> list[tuple[float, np.ndarray]]:
    return [(e["t"], np.array(e["position"])) for e in flight.events if e.get("event") == "target"]


def _median(values) -> float:
    """Median of the finite values; nan when there are none (a flight that never arrived)."""
    v = [x for x in values if np.isfinite(x)]
    return float(np.median(v)) if v else float("nan")


def hover_square_section(flights: dict, figdir: Path) -> tuple[list[str], dict]:
    """Legs from waypoint 1 to 2 (the 4 m forward flight), box plots, views; returns lines, facts."""
    lines, facts, arrival, energy = [], {}, {}, {}
    rows = ["| flight | legs | forward-leg arrival [s] (median) | forward-leg E(T) (median) | overshoot [m] (max) "
            "| dive [m] (max) | crash |", "|---|---|---|---|---|---|---|"]
    for name, (f, s) in flights.items():
        u = normalized_commands(f)
        sw = _switches(f)
        corners = _corners(f)
        if u is None or f.truth is None or corners is None or len(corners) < 2:
            continue
        legs = hover_legs(f.truth.t, f.truth.v[:, 0:3], f.cmd.t, u, sw)
        fwd = [g for g in legs if np.allclose(g.target, corners[1]) and np.allclose(g.origin, corners[0])]
        arrival[name] = [g.arrival for g in fwd]
        energy[name] = [g.energy for g in fwd]
        over = max((g.overshoot for g in fwd), default=float("nan"))
        dive = max((g.dive for g in fwd), default=float("nan"))
        facts[name] = {"arrival_median": _median(arrival[name]), "energy_median": _median(energy[name]),
                       "overshoot_max": over, "dive_max": dive, "crashed": s["crashed"], "n_fwd": len(fwd),
                       "arrived_all": all(np.isfinite(g.arrival) for g in legs) and len(legs) > 0,
                       "overshoot_all_max": max((g.overshoot for g in legs), default=float("nan"))}
        rows.append(f"| {name} | {len(legs)} | {facts[name]['arrival_median']:.2f} | {facts[name]['energy_median']:.2f} "
                    f"| {over:.3f} | {dive:.3f} | {s['crash_reason'] or 'no'} |")
    names = list(flights)
    fl = [flights[n][0] for n in names]
    figs = [plots.box_plot(arrival, "arrival time [s]", figdir / "hover_arrival_box.png",
                           "4 m forward flight (waypoint 1 -> 2): arrival time"),
            plots.box_plot(energy, "E(T)", figdir / "hover_energy_box.png", "4 m forward flight: energy E(T)"),
            plots.top_down(fl, names, figdir / "hover_top_down.png", _corners(fl[0]), "hover-to-hover, top-down"),
            plots.side_view(fl, names, figdir / "hover_side.png", "hover-to-hover, side view")]
    lines += rows + [""] + [f"![{p.stem}]({p.name})" for p in figs]
    return lines, facts


def track_section(flights: dict, figdir: Path, tag: str) -> tuple[list[str], dict]:
    """G&CNet vs the DFBC sweep: energy over time with lap marks, views, rotor commands."""
    rows = ["| flight | outcome | laps | lap times [s] | E at lap 4: commands / rotor speeds | E per lap | "
            "saturated commands, worst rotor (whole flight) | at the plant's limit u_max, worst rotor |",
            "|---|---|---|---|---|---|---|---|"]
    facts: dict = {"dfbc": {}, "gcnet": None}
    labels, fl, laps_all = [], [], []
    for name, (f, s) in flights.items():
        u = normalized_commands(f)
        corners = _corners(f)
        if corners is None:
            corners = _track_corners()
        if u is None or f.truth is None:
            continue
        t0 = f.cmd.t[0]
        passes = gate_passes(f.truth.t, f.truth.v[:, 0:3], corners, radius=1.2)
        laps = lap_times(passes, t0)[:4]
        e = energy_curve(f.cmd.t, u)
        e_laps = [float(np.interp(t0 + lt, f.cmd.t, e)) for lt in laps]
        outcome = f"crash ({s['crash_reason']})" if s["crashed"] else ("finished" if len(laps) >= 4 else "incomplete")
        per_rotor = saturation(u)
        sat = float(per_rotor.max())
        # the same integral of what the rotors turned, and the share of commands at what they can reach
        w = normalized_speeds(f)
        e_speeds = (float(np.interp(t0 + laps[3], f.rotors.t, energy_curve(f.rotors.t, w)))
                    if w is not None and len(laps) >= 4 else None)
        u_max = float((f.event("start") or {}).get("u_max", 1.0))
        at_limit = np.mean(u >= u_max - 1e-3, axis=0) if len(u) else np.zeros(4)
        rows.append(f"| {name} | {outcome} | {len(laps)} | {', '.join(f'{x:.2f}' for x in laps)} | "
                    f"{e_laps[3] if len(e_laps) >= 4 else float('nan'):.2f} / "
                    f"{e_speeds if e_speeds is not None else float('nan'):.2f} | "
                    f"{e_laps[-1] / len(e_laps) if e_laps else float('nan'):.2f} | {100 * sat:.0f}% | "
                    f"{100 * float(at_limit.max()):.0f}% (rotor {int(np.argmax(at_limit)) + 1}, u_max {u_max:.3f}) |")
        rec = {"finished": outcome == "finished", "laps": laps, "energy_4": e_laps[3] if len(e_laps) >= 4 else None,
               "energy_4_speeds": e_speeds, "time_4": laps[3] if len(laps) >= 4 else None, "crashed": s["crashed"],
               "saturation": sat, "worst_rotor": int(np.argmax(per_rotor)) + 1, "u_max": u_max,
               "at_limit": float(at_limit.max()), "at_limit_rotor": int(np.argmax(at_limit)) + 1}
        if name.startswith("dfbc"):
            facts["dfbc"][name] = rec
        else:
            facts["gcnet"] = rec
        labels.append(name)
        fl.append(f)
        laps_all.append(laps)
    lines = rows + [""]
    if fl:
        figs = [plots.energy_over_time(fl, labels, laps_all, figdir / f"{tag}_energy.png",
                                       f"{tag}: energy over time (dots: lap ends, x: crash)"),
                plots.top_down(fl, labels, figdir / f"{tag}_top_down.png", _track_corners(), f"{tag}: top-down")]
        pick = [i for i, n in enumerate(labels) if not n.startswith("dfbc")]
        dfbc_ok = [i for i, n in enumerate(labels) if n.startswith("dfbc") and facts["dfbc"][n]["finished"]]
        dfbc_bad = [i for i, n in enumerate(labels) if n.startswith("dfbc") and not facts["dfbc"][n]["finished"]]
        pick += dfbc_ok[-1:] + dfbc_bad[:1]
        if pick:
            figs.append(plots.rotor_commands([fl[i] for i in pick], [labels[i] for i in pick],
                                             figdir / f"{tag}_rotor_commands.png",
                                             title=f"{tag}: normalized rotor commands (G&CNet, fastest finishing and "
                                                   f"first failing DFBC)"))
        lines += [f"![{p.stem}]({p.name})" for p in figs]
    return lines, facts


def _track_corners() -> np.ndarray:
    """(4, 3) the track's corners [m], from their one definition (quad_model's config/track.yaml)."""
    from quad_model.track import track_corners

    return np.array(track_corners(), dtype=float)


def altitude_section(flights: dict, figdir: Path) -> tuple[list[str], dict]:
    fl = [f for f, _ in flights.values()]
    names = list(flights)
    if not fl:
        return [], {}
    f, s = next(iter(flights.values()))
    corners = _corners(f)
    passes = gate_passes(f.truth.t, f.truth.v[:, 0:3], corners, radius=1.2) if corners is not None else []
    miss = [d for k, _, d in passes]
    high = [d for k, _, d in passes if corners is not None and k == 2]
    facts = {"crashed": s["crashed"], "passes": len(passes), "max_miss": max(miss, default=float("nan")),
             "high_gate_miss": max(high, default=float("nan"))}
    figs = [plots.top_down(fl, names, figdir / "altitude_top_down.png", corners, "one waypoint 1 m higher: top-down"),
            plots.altitude_over_time(fl, names, figdir / "altitude_height.png", "height over time")]
    lines = [f"Gate passes: {len(passes)}, largest miss distance {facts['max_miss']:.3f} m "
             f"(raised gate: {facts['high_gate_miss']:.3f} m); crash: {s['crash_reason'] or 'no'}.", ""]
    lines += [f"![{p.stem}]({p.name})" for p in figs]
    return lines, facts


def _alpha(name: str) -> float:
    return float(name.split("_")[-1])


def _energy_of(rec: dict, energy: str) -> float | None:
    """A track flight's E(4 laps) as a rule names it: of the commands or of the rotor speeds."""
    return rec.get("energy_4") if energy == "commands" else rec.get("energy_4_speeds")


def weight_verdict(r: dict, rule) -> tuple[str, bool | None]:
    """Claims 5 and 5b: the DFBC sweep and the G&CNet with the side weight (``r``: the track
    facts of one experiment) judged by ``rule`` (verdicts.yaml: claims.weight_fails_early) ->
    (what the flights show, verdict; None when not flown or the facts lack a figure the rule
    needs)."""
    g, dfbc = r.get("gcnet"), r.get("dfbc", {})
    if not g or not dfbc:
        return "not flown", None
    fin = {k: v for k, v in dfbc.items() if v["finished"]}
    best = max(fin, key=_alpha, default=None)
    fail = min((k for k, v in dfbc.items() if not v["finished"]), key=_alpha, default=None)
    f = dfbc.get(fail)
    sat_key = "at_limit" if rule.saturation_limit == "plant" else "saturation"
    sat = None if f is None else f.get(sat_key)
    e_g = _energy_of(g, rule.energy)
    e_d = {k: _energy_of(v, rule.energy) for k, v in fin.items()}
    where = "the plant's limit" if rule.saturation_limit == "plant" else "u = 1"
    ours = (f"last finishing DFBC alpha: {_alpha(best) if best else None}; "
            + ((f"alpha {_alpha(fail):g}: {'crash' if f['crashed'] else 'did not finish'}, "
                + (f"rotor {f.get('at_limit_rotor' if sat_key == 'at_limit' else 'worst_rotor')} at {where} in "
                   f"{100 * sat:.0f}% of its commands; " if sat is not None else
                   f"its share of commands at {where} not in the facts; ")) if f else "no DFBC failure; ")
            + f"G&CNet finished 4 laps: {g['finished']}")
    if g["finished"] and best:
        en = "rotor speeds" if rule.energy == "rotor_speeds" else "commands"
        ours += (f", lap 4 at {g['time_4']:.2f} s (fastest finishing DFBC: "
                 f"{min(v['time_4'] for v in fin.values()):.2f} s)")
        if e_g is not None and all(v is not None for v in e_d.values()):
            ours += f", E(4 laps) from {en} {e_g:.2f} (least of the finishing DFBCs: {min(e_d.values()):.2f})"
    a = rule.last_finishing_alpha
    # each part of the rule: True, False, or None where the facts lack the figure it needs; any
    # False decides; otherwise a missing figure leaves the verdict open
    parts = [bool(g["finished"]), best is not None and a.min - 1e-9 <= _alpha(best) <= a.max + 1e-9, f is not None,
             None if sat is None else sat >= rule.min_failing_saturation]
    if rule.gcnet_less_energy_than_every_finishing_dfbc and g["finished"]:
        parts.append(None if e_g is None or any(v is None for v in e_d.values()) else all(e_g < e for e in e_d.values()))
    if rule.gcnet_faster_than_every_finishing_dfbc and g["finished"]:
        parts.append(all(g["time_4"] < v["time_4"] for v in fin.values()))
    if False in parts:
        return ours, False
    if None in parts:
        return ours + " (a figure this rule needs is not in the facts: report again from the bags)", None
    return ours, True


def claims(facts: dict, rules) -> list[str]:
    """The paper's claims next to what the flights show (text from the figures, never assumed),
    each judged by its pre-registered rule (``rules``: verdicts.yaml's claims section,
    ``flight_campaigns.verdicts.Claims``), which the row prints beside its verdict."""
    out = ["| # | paper | our flights | rule (config/verdicts.yaml) | agrees? |", "|---|---|---|---|---|"]
    h = facts.get("hover_square", {})

    def row(n, paper, ours, rule, ok):
        out.append(f"| {n} | {paper} | {ours} | {rule.text()} | {'yes' if ok else ('no' if ok is False else 'n/a')} |")

    ni = h.get("nominal_ideal")
    r1 = rules.hover_no_overshoot
    row(1, "nominal G&CNet, ideal plant: reaches every hover waypoint without overshoot",
        f"all legs arrived: {ni['arrived_all']}, largest overshoot {ni['overshoot_all_max']:.3f} m" if ni else "not flown",
        r1, (ni["arrived_all"] and ni["overshoot_all_max"] < r1.max_overshoot_m) if ni else None)
    ng = h.get("nominal_gap")
    r2 = rules.gap_dives_or_overshoots
    row(2, "under the reality gap the nominal G&CNet dives and overshoots",
        f"forward leg: dive {ng['dive_max']:.3f} m, overshoot {ng['overshoot_max']:.3f} m (ideal: "
        f"{ni['dive_max']:.3f} / {ni['overshoot_max']:.3f} m)" if ng and ni else "not flown", r2,
        (ng["overshoot_max"] > ni["overshoot_max"] + r2.margin_m or ng["dive_max"] > ni["dive_max"] + r2.margin_m)
        if ng and ni else None)
    ag = h.get("adaptive_gap")
    row(3, "the adaptive G&CNet reduces that overshoot and the energy of the 4 m forward flight",
        f"adaptive under the gap: overshoot {ag['overshoot_max']:.3f} m, median E(T) {ag['energy_median']:.2f} "
        f"(nominal: {ng['overshoot_max']:.3f} m, {ng['energy_median']:.2f})" if ag and ng else "not flown",
        rules.adaptive_reduces,
        (ag["overshoot_max"] < ng["overshoot_max"] and ag["energy_median"] < ng["energy_median"]) if ag and ng else None)
    w = facts.get("waypoint_track", {})
    g = w.get("gcnet")
    r4 = rules.track_energy
    fin = {k: v for k, v in w.get("dfbc", {}).items() if v["finished"]}
    paper4 = "on the track the adaptive G&CNet uses less energy than every DFBC alpha that finishes"
    e_g = _energy_of(g, r4.energy) if g else None
    e_d = {k: _energy_of(v, r4.energy) for k, v in fin.items()}
    if g and e_g is not None and fin and all(v is not None for v in e_d.values()):
        row(4, paper4, f"G&CNet E(4 laps) {e_g:.2f} in {g['time_4']:.1f} s; DFBC: "
            + ", ".join(f"{k.split('_')[-1]}: {v:.2f}" for k, v in e_d.items()), r4,
            all(e_g < v for v in e_d.values()))
    else:
        row(4, paper4, "not flown, nothing finished, or a figure the rule needs is not in the facts", r4, None)
    r5 = rules.weight_fails_early
    ours, ok = weight_verdict(facts.get("robustness", {}), r5)
    row(5, "with the weight DFBC fails early (paper: alpha = 1.05), the G&CNet flies on", ours, r5, ok)
    rg = facts.get("robustness_gap", {})
    if rg.get("gcnet") and rg.get("dfbc"):
        ours, ok = weight_verdict(rg, r5)
    else:
        ours, ok = "not flown (flight-experiment run robustness_gap)", None
    row("5b", f"claim 5 under a reality gap: {rg.get('gap', 'the found gap')}", ours, r5, ok)
    a = facts.get("altitude", {})
    r6 = rules.altitude
    row(6, "the track with one waypoint 1 m higher, flown by the waypoint network",
        f"{a.get('passes', 0)} gate passes, no crash: {not a.get('crashed', True)}" if a else "not flown", r6,
        (not a["crashed"] and a["passes"] >= r6.min_gate_passes) if a else None)
    return out


#: the sag curve's figures (``flight-robustness report`` writes them beside the maps)
SAG_CURVE_FILE = Path("robustness_maps") / "sag_curve.json"


def sag_claim_lines(curve: dict) -> list[str]:
    """Claim 5 said as it is, from the sag curve (``flight_campaigns.robustness_sag``): which battery
    sags make the DFBC with the side weight first fail at the paper's alpha, that this sag is
    fitted, and the G&CNet's margin to its own first failing sag."""
    paper = curve["paper_first_failing_alpha"]
    pairs = [(s, a) for s, a in zip(curve["sags"], curve["dfbc_first_failing_alpha"])]
    match = [s for s, a in pairs if a is not None and abs(a - paper) < 1e-9]
    g = curve.get("gcnet_first_failing_sag")
    lines = ["## Claim 5 said as it is", "",
             f"The DFBC with the side weight fails first at alpha {paper:g} (the paper's figure) only under a "
             "battery sag (rotors that cannot reach the model's top speed) of "
             + ((f"{min(match):g} %" if min(match) == max(match) else f"{min(match):g}-{max(match):g} %")
                if match else "none of the sags flown")
             + f" ({curve['sags'][0]:g}-{curve['sags'][-1]:g} % flown in {curve['step']:g} % steps, "
             f"{curve['starts']} starts per alpha; [sag curve](robustness_maps.md#claim-5-said-as-it-is-the-dfbcs-first-"
             "failing-alpha-against-battery-sag)). That sag is fitted: it is the one free parameter chosen so that "
             "the DFBC fails where the paper's did, not a measurement of the paper's vehicle. No citable figure for "
             "the Bebop's loss of top rotor speed under battery sag was found, so claim 5b shows that such a gap "
             "can explain the paper's alpha, not that it does.",
             "",
             (f"The G&CNet with the side weight first fails at {g:g} % sag"
              + (f": a margin of {g - max(match):g} percentage points above the fitted sag." if match else ".")
              if g is not None else
              f"The G&CNet with the side weight finishes at every sag flown (up to {curve['sags'][-1]:g} %): its "
              "margin above the fitted sag is at least that far.")]
    return lines


def report_experiments(names: list[str], exps: dict, out: Path, reports: Path, rules) -> tuple[Path, list[str]]:
    """Write reports/<experiment>.md for each experiment with bags under ``out`` and the claims
    table in reports/README.md, each claim judged by ``rules`` (verdicts.yaml's claims section);
    -> (README path, the experiments rebuilt from bags now). The claims page says which pages
    were rebuilt now and which are kept from an earlier report, and, when the robustness report
    wrote the sag curve under ``reports``, claim 5 as it is (``sag_claim_lines``)."""
    reports.mkdir(parents=True, exist_ok=True)
    facts_all: dict = {}
    rebuilt: list[str] = []
    sections = {"headline": lambda fl: track_section(fl, reports, "headline"),
                "hover_square": lambda fl: hover_square_section(fl, reports),
                "waypoint_track": lambda fl: track_section(fl, reports, "waypoint_track"),
                "robustness": lambda fl: track_section(fl, reports, "robustness"),
                "robustness_gap": lambda fl: track_section(fl, reports, "robustness_gap"),
                "altitude": lambda fl: altitude_section(fl, reports)}
    for name in (n for n in exps if n in names):
        flights = _flights(out, name)
        if not flights:
            continue
        lines, facts = sections[name](flights)
        if exps[name].get("gap"):
            facts["gap"] = exps[name]["gap"]
        facts_all[name] = facts
        rebuilt.append(name)
        (reports / f"{name}.md").write_text(f"# {name}\n\n{exps[name].get('description', '')}\n\n"
                                            + "\n".join(lines) + "\n")
    facts_file = reports / "facts.json"
    old = json.loads(facts_file.read_text()) if facts_file.is_file() else {}
    facts_all = {**old, **facts_all}  # reporting one experiment keeps the others' figures
    facts_file.write_text(json.dumps(facts_all, indent=2, default=float))
    text = ["# The paper's claims against our flights", "",
            "Every figure below comes from the recorded bags (`flight-experiment report all` rebuilds it). Each "
            "verdict comes from the rule printed beside it, fixed in `src/flight_campaigns/config/verdicts.yaml` "
            "before the flights it judges; a rule changes only in a commit of its own that says why, never in "
            "the same commit as the figures it judges (docs/verdicts.md).", ""]
    text += claims(facts_all, rules) + [""]
    sag = reports / SAG_CURVE_FILE
    if sag.is_file():
        text += sag_claim_lines(json.loads(sag.read_text())) + [""]
    text += [f"- [{n}]({n}.md): " + ("rebuilt from its bags by the last report" if n in rebuilt else
                                     "kept from an earlier report (no bags of it were given to the last one)")
             for n in exps if (reports / f"{n}.md").is_file()]
    path = reports / "README.md"
    path.write_text("\n".join(text) + "\n")
    return path, rebuilt
