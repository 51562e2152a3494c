"""``reports/robustness_maps.md``: the robustness maps of ``flight-robustness sweep`` with their
uncertainty (every rate with its Wilson interval, pooled over the seed sets, and the sets'
spread), the tolerated range of each axis per controller by verdicts.yaml's rule, how the
failures fail, the graph spot checks with the batch-vs-graph difference and its interval, and the
sag curve (claim 5 as it is)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from flight_analysis.intervals import difference

from .robustness_flights import OUTCOMES
from .verdicts import verdicts


def _pct(x: float) -> str:
    return f"{100 * x:.0f}"


def rate_text(p: dict) -> str:
    """'97% [95, 98]': a pooled point's rate and its interval, in %."""
    lo, hi = p["interval"]
    return f"{_pct(p['success'])}% [{_pct(lo)}, {_pct(hi)}]"


def success_plots(points: list[dict], path: Path, criterion: float) -> Path:
    """One panel per axis: each controller's pooled success rate against the value, with its
    Wilson interval as error bars and the criterion as a dashed line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from quad_sim.gaps import AXES

    axes = [a for a in AXES if any(p["axis"] == a for p in points)]
    controllers = sorted({p["controller"] for p in points})
    cols = 2 if len(axes) > 1 else 1
    rows = -(-len(axes) // cols)
    fig, axs = plt.subplots(rows, cols, figsize=(7 * cols, 2.8 * rows), squeeze=False)
    for ax in axs.ravel()[len(axes):]:
        ax.axis("off")
    for ax, name in zip(axs.ravel(), axes):
        a = AXES[name]
        for c in controllers:
            pts = sorted((p for p in points if p["axis"] == name and p["controller"] == c), key=lambda p: p["value"])
            if not pts:
                continue
            v = np.array([p["value"] for p in pts])
            r = np.array([p["success"] for p in pts])
            lo = np.array([p["interval"][0] for p in pts])
            hi = np.array([p["interval"][1] for p in pts])
            ax.errorbar(v, 100 * r, yerr=100 * np.vstack([r - lo, hi - r]), marker="o", ms=3, capsize=2, lw=1,
                        label=c)
        ax.axhline(100 * criterion, color="k", ls="--", lw=0.8)
        ax.set_ylim(-3, 103)
        ax.set_title(f"{a.label} [{a.unit}]" if a.unit else a.label, fontsize=9)
        ax.set_ylabel("success [%]", fontsize=8)
        ax.tick_params(labelsize=7)
    axs.ravel()[0].legend(fontsize=7, loc="lower left")
    fig.suptitle(f"success rate with its 95% Wilson interval (dashed: the criterion {100 * criterion:.0f}%)", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.98))
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def energy_heatmaps(points: list[dict], path: Path) -> Path:
    """One row of cells per controller, one panel per axis: the median energy."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from quad_sim.gaps import AXES

    axes = [a for a in AXES if any(p["axis"] == a for p in points)]
    controllers = sorted({p["controller"] for p in points})
    cols = 2 if len(axes) > 4 else 1
    rows = -(-len(axes) // cols)
    fig, axs = plt.subplots(rows, cols, figsize=(8 * cols, 1.0 + 0.5 * max(len(controllers), 2) * rows), squeeze=False)
    for ax in axs.ravel()[len(axes):]:
        ax.axis("off")
    for ax, name in zip(axs.ravel(), axes):
        a = AXES[name]
        values = [v for v in a.values if any(p["axis"] == name and p["value"] == v for p in points)]
        g = np.full((len(controllers), len(values)), np.nan)
        for p in points:
            if p["axis"] == name and p["value"] in values and p.get("energy_median") is not None:
                g[controllers.index(p["controller"]), values.index(p["value"])] = p["energy_median"]
        im = ax.imshow(g, aspect="auto", cmap="viridis")
        ax.set_xticks(range(len(values)), [f"{v:g}" for v in values], fontsize=7)
        ax.set_yticks(range(len(controllers)), controllers, fontsize=8)
        ax.set_title(f"{a.label} [{a.unit}]" if a.unit else a.label, fontsize=9)
        fig.colorbar(im, ax=ax, fraction=0.025, pad=0.01)
    fig.suptitle("median energy (integral of ||u||^2 of the commands, s)", fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 0.985))
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def tolerated_table(points: list[dict], raw: list[dict]) -> list[str]:
    """Per axis and controller: the tolerated range of the pooled points, and, when a seed set
    alone gives another, each set's range."""
    from quad_sim.gaps import AXES

    from .robustness_points import pooled, tolerated

    rule = verdicts().maps
    controllers = sorted({p["controller"] for p in points})
    axes = [a for a in AXES if any(p["axis"] == a for p in points)]
    sets = sorted({r.get("seed_set", 0) for r in raw})
    per_set = {s: pooled([r for r in raw if r.get("seed_set", 0) == s], rule.confidence) for s in sets}

    def cell(pts, c, name) -> str:
        swept = sorted(p["value"] for p in pts if p["controller"] == c and p["axis"] == name)
        r = tolerated(pts, c, name, rule.criterion)
        if not swept:
            return "not swept"
        if r is None:
            return "fails at nominal"
        # an end at the sweep's own end is marked +: tolerated at least that far
        lo = f"{r[0]:g}" + ("+" if r[0] == swept[0] and r[0] != AXES[name].nominal else "")
        hi = f"{r[1]:g}" + ("+" if r[1] == swept[-1] and r[1] != AXES[name].nominal else "")
        return f"{lo} .. {hi}"

    lines = ["| axis | " + " | ".join(controllers) + " |", "|---|" + "---|" * len(controllers)]
    for name in axes:
        cells = []
        for c in controllers:
            whole = cell(points, c, name)
            # the sets that flew this map (a map flown on fewer sets than the others compares those)
            each = [e for e in (cell(per_set[s], c, name) for s in sets) if e != "not swept"]
            cells.append(whole if len(each) < 2 or all(e == whole for e in each) else
                         f"{whole} (sets: {'; '.join(each)})")
        a = AXES[name]
        lines.append(f"| {a.label} [{a.unit}] | " + " | ".join(cells) + " |")
    return lines


def adaptive_gain(points: list[dict]) -> list[str]:
    """Where the adaptive network's moment input changes the rate: per axis, the values where the
    difference adaptive - nominal has an interval (Newcombe) that excludes 0."""
    from quad_sim.gaps import AXES

    conf = verdicts().maps.confidence
    by = {(p["controller"], p["axis"], p["value"]): p for p in points}
    rows = []
    for name in AXES:
        vals = [v for v in AXES[name].values if ("hover_nominal", name, v) in by and ("hover_adaptive", name, v) in by]
        if not vals:
            continue
        cells = []
        for v in vals:
            a, nm = by[("hover_adaptive", name, v)], by[("hover_nominal", name, v)]
            d, lo, hi = difference(a["k"], a["n"], nm["k"], nm["n"], conf)
            if lo > 0 or hi < 0:
                cells.append(f"{v:g}: {100 * d:+.0f} [{100 * lo:+.0f}, {100 * hi:+.0f}]")
        rows.append(f"| {AXES[name].label} [{AXES[name].unit}] | " + (", ".join(cells) or "nowhere") + " |")
    if not rows:
        return []
    return ["| axis | where they differ, value: adaptive - nominal success [points, 95% interval] |", "|---|---|", *rows]


def failure_table(points: list[dict]) -> list[str]:
    """Per controller and axis, how its failed flights failed, summed over the axis's values."""
    from quad_sim.gaps import AXES

    fails = [o for o in OUTCOMES if o != "success"]
    rows = ["| controller | axis | flights | failed | " + " | ".join(fails) + " |", "|---|---|---|---|" + "---|" * len(fails)]
    for c in sorted({p["controller"] for p in points}):
        for name in AXES:
            pts = [p for p in points if p["controller"] == c and p["axis"] == name]
            if not pts:
                continue
            tot = {o: sum(p["outcomes"][o] for p in pts) for o in OUTCOMES}
            n = sum(p["n"] for p in pts)
            failed = n - tot["success"]
            rows.append(f"| {c} | {name} | {n} | {failed} | " + " | ".join(str(tot[o]) for o in fails) + " |")
    return rows


def spot_table(spots: list[dict]) -> list[str]:
    """The graph spot checks: per map point, the batch's and the graph's rate on the same starts
    with their intervals and the difference with its interval; a difference whose interval
    excludes 0 is a disagreement, a finding."""
    conf = verdicts().maps.confidence
    rows = ["| controller | axis | value | role | starts | batch | graph | graph - batch [points, 95% interval] | "
            "agree |", "|---|---|---|---|---|---|---|---|---|"]
    found = 0
    for r in sorted(spots, key=lambda r: (r["controller"], r["axis"], r["value"])):
        b, g = r["batch"], r["graph"]
        d, lo, hi = difference(g["k"], g["n"], b["k"], b["n"], conf)
        agree = lo <= 0 <= hi
        found += not agree
        rows.append(f"| {r['controller']} | {r['axis']} | {r['value']:g} | {r.get('role', '-')} | {b['n']} | "
                    f"{b['k']}/{b['n']} | {g['k']}/{g['n']} | {100 * d:+.0f} [{100 * lo:+.0f}, {100 * hi:+.0f}] | "
                    f"{'yes' if agree else '**no**'} |")
    head = [f"{len(spots) - found} of {len(spots)} spot checks agree: the graph's rate minus the batch's on the same "
            "starts has an interval (Newcombe's hybrid score, 95%) that holds 0. "
            + (f"**{found} disagree: a finding; the batch maps are not the graph's there.**" if found else
               "None disagrees beyond its interval."), ""]
    return head + rows


def sag_section(sag: dict[str, list[dict]], figdir: Path) -> list[str]:
    """Claim 5 as it is: the sag curve's table and plot, and its figures for the claims page
    (``robustness_maps/sag_curve.json``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .robustness_sag import curve

    rule = verdicts().sag_curve
    c = curve(sag)
    if c is None:
        return []
    (figdir / "sag_curve.json").write_text(json.dumps(c, indent=1) + "\n")
    g = {r["sag"]: r for r in sag["gcnet"]}
    rows = ["| sag [%] | DFBC first failing alpha | its finishing rate | last alpha that finishes | its rate | "
            "G&CNet finishing rate |", "|---|---|---|---|---|---|"]
    xs, ys, unc_lo, unc_hi = [], [], [], []
    for r in sag["dfbc"]:
        if r["sag"] not in g:
            continue
        fail = next((a for a in r["alphas"] if a["alpha"] == r["first_failing_alpha"]), None)
        ok = [a for a in r["alphas"] if a["k"] / a["n"] >= rule.criterion and
              (fail is None or a["alpha"] < fail["alpha"])]
        last = ok[-1] if ok else None
        rate = (lambda a: f"{a['k']}/{a['n']} [{_pct(a['interval'][0])}, {_pct(a['interval'][1])}]%")
        gr = g[r["sag"]]
        rows.append(f"| {r['sag']:g} | {fail['alpha'] if fail else 'none flown'} | {rate(fail) if fail else '-'} | "
                    f"{last['alpha'] if last else '-'} | {rate(last) if last else '-'} | {rate(gr)} |")
        if fail:
            # the alphas whose interval holds the criterion: where the first failure could also lie
            unsure = [a["alpha"] for a in r["alphas"] if a["interval"][0] <= rule.criterion <= a["interval"][1]]
            xs.append(r["sag"])
            ys.append(fail["alpha"])
            unc_lo.append(min(unsure + [fail["alpha"]]))
            unc_hi.append(max(unsure + [fail["alpha"]]))
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6.5), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    if xs:
        y = np.array(ys)
        a1.errorbar(xs, y, yerr=np.vstack([y - np.array(unc_lo), np.array(unc_hi) - y]), fmt="o", ms=4, capsize=2,
                    color="tab:red", label="DFBC first failing alpha (bars: alphas whose interval holds the criterion)")
    a1.axhline(rule.paper_first_failing_alpha, color="k", ls="--", lw=1, label=f"paper: {rule.paper_first_failing_alpha:g}")
    gf = c["gcnet_first_failing_sag"]
    for ax in (a1, a2):
        if gf is not None:
            ax.axvline(gf, color="tab:blue", ls=":", lw=1.5)
    if gf is not None:
        a1.plot([], [], color="tab:blue", ls=":", label=f"G&CNet first fails at {gf:g} % sag")
    a1.set_ylabel("alpha")
    a1.legend(fontsize=7)
    a1.set_title("with the side weight: the DFBC's first failing alpha against battery sag", fontsize=10)
    gs = sorted(g)
    gr = np.array([g[s]["k"] / g[s]["n"] for s in gs])
    glo = np.array([g[s]["interval"][0] for s in gs])
    ghi = np.array([g[s]["interval"][1] for s in gs])
    a2.errorbar(gs, 100 * gr, yerr=100 * np.vstack([gr - glo, ghi - gr]), fmt="o-", ms=3, capsize=2, color="tab:blue")
    a2.axhline(100 * rule.criterion, color="k", ls="--", lw=0.8)
    a2.set_ylabel("G&CNet finishing [%]")
    a2.set_xlabel("battery sag: w_max lowered by [%]")
    fig.tight_layout()
    fig.savefig(figdir / "sag_curve.png", dpi=100)
    plt.close(fig)
    return ([f"Rule: {rule.text()}; flown with the side weight, starts drawn from the maps' track start box, the same "
             "starts for every alpha and for the G&CNet at a sag.", ""] + rows
            + ["", "![sag_curve](robustness_maps/sag_curve.png)", ""])


def weight_section(points: list[dict]) -> list[str]:
    """The earlier search for the fifth claim's gap (``--controllers dfbc_weight``): per gap on
    top of the side weight, the DFBC's largest finishing alpha and how the first failing one
    fails (one start per gap)."""
    from quad_sim.gaps import AXES

    pts = sorted(points, key=lambda p: (list(AXES).index(p["axis"]), p["value"]))
    rows = ["| gap on top of the side weight | largest alpha that finishes | first failure | its most saturated rotor: "
            "at w_max for (longest stretch) | share of that flight at w_max |", "|---|---|---|---|---|"]
    for p in pts:
        fail = next((f for f in p["flights"] if f["alpha"] == p["first_failed_alpha"]), None)
        gap = "none (the weight alone)" if p["value"] == AXES[p["axis"]].nominal else AXES[p["axis"]].describe(p["value"])
        rows.append(f"| {gap} | {p['largest_finished_alpha'] if p['largest_finished_alpha'] is not None else '-'} | "
                    + (f"alpha {fail['alpha']:g}: {fail['outcome']} | rotor {fail['longest_at_limit_rotor']}: "
                       f"{fail['longest_at_limit_s']:.2f} s | {100 * max(fail['rotor_at_limit_fraction']):.0f}% |"
                       if fail else "none up to the sweep's end | - | - |"))
    return rows


def write_report(points: list[dict], reports: Path, spots: list[dict] | None = None,
                 sag: dict[str, list[dict]] | None = None) -> Path:
    """The report and its figures under ``reports``; ``points``: every record of every seed set
    (``load_points``); -> the page."""
    from quad_sim.gaps import AXES

    from .robustness_flights import WEIGHT_CONTROLLER
    from .robustness_points import pooled

    rules = verdicts()
    rule = rules.maps
    weight = [p for p in points if p["controller"] == WEIGHT_CONTROLLER]
    raw = [p for p in points if p["controller"] != WEIGHT_CONTROLLER and "k" in p]
    merged = pooled(raw, rule.confidence)
    reports.mkdir(parents=True, exist_ok=True)
    figdir = reports / "robustness_maps"
    figdir.mkdir(exist_ok=True)
    lines = ["# Robustness maps: how large a reality gap each controller survives", "",
             "Made by `flight-robustness sweep` / `flight-robustness report --reports reports` (batch simulator, "
             "graph's 500 Hz control; the gap axes and their plants: `quad_sim.gaps`; method and limits: "
             "`flight_campaigns.robustness`). The rules below are fixed in `src/flight_campaigns/config/verdicts.yaml` "
             "before the flights they judge; a rule changes only in a commit of its own that says why, never in the "
             "same commit as these figures (docs/verdicts.md).", "",
             f"- Maps: {rule.text()}.",
             f"- Draws (pre-registered): {rule.draws} independent draws per point and seed set, fresh for every point (hover: the near "
             f"region of the hover box; track: {rule.track_start_box.text()}), repeated on {rule.seed_sets} seed sets.",
             f"- Sag curve: {rules.sag_curve.text()}.",
             f"- Spot checks: {rules.spots.starts} of the map point's own starts flown through the graph per point.",
             "- Mocap latency: from 20 ms on every pose arrives later than the EKF's mocap_apply_delay "
             "(estimators.yaml, 20 ms) and is dropped, so the EKF never starts; that cliff is the estimator's "
             "window, not the controllers'."]
    if not merged:
        lines += ["", "No points yet: run `flight-robustness sweep`."]
    else:
        ns = sorted({p["n"] for p in merged})
        sets = sorted({s for p in merged for s in p["seed_sets"]})
        short = [p for p in merged if p["n"] < rule.draws * rule.seed_sets]
        if short:
            by_axis: dict[str, set] = {}
            for p in short:
                by_axis.setdefault(p["axis"], set()).add((p["n"], len(p["seed_sets"])))
            which = "; ".join(f"{AXES[a].label}: " + ", ".join(f"{n} flights on {k} seed set{'s' * (k > 1)}"
                                                                for n, k in sorted(v))
                              for a, v in ((a, by_axis[a]) for a in AXES if a in by_axis))
            lines += ["", f"**{len(short)} of {len(merged)} points hold fewer flights than the rule's {rule.draws} x "
                      f"{rule.seed_sets} seed sets ({which}): their intervals are wider, and where they come from "
                      "one seed set no spread is shown.**"]
        lines += ["", f"{len(merged)} points, {', '.join(map(str, ns))} flights each pooled over seed sets "
                  f"{', '.join(map(str, sets))}. Tolerated range: the values around the nominal where the lower end of "
                  f"the pooled rate's interval is at least {rule.criterion:g} (hover: reach and hold the target; "
                  "track_adaptive: 4 laps without a crash; DFBC: the laps flown without a crash and within 0.5 m of the "
                  "reference); a + marks an end at the sweep's own end (tolerated at least that far); where a seed "
                  "set alone gives another range, each set's follows. Mocap latency and sensor noise fly in the graph's "
                  "own loop with the EKF and the moment estimator (hover networks only); the other axes in the batch "
                  "simulator on the true state, the adaptive networks' moment input through the estimator's filter.",
                  "", *tolerated_table(merged, raw), ""]
        gain = adaptive_gain(merged)
        if gain:
            lines += ["Where the moment input changes the rate: the adaptive hover network against the nominal one at "
                      "the same gap and the same draws.", "", *gain, ""]
        lines += ["How the failures fail (a failed flight is the first of: crash, saturation-limited, steady offset, "
                  "no reach; the estimator loop records no commands, so its failures have no saturation class).", "",
                  *failure_table(merged), ""]
        success_plots(merged, figdir / "success.png", rule.criterion)
        energy_heatmaps(merged, figdir / "energy.png")
        lines += ["![success](robustness_maps/success.png)", "", "![energy](robustness_maps/energy.png)"]
    if not spots:
        lines += ["", "## Graph spot checks", "", "None flown for these maps (`flight-robustness spot` flies them: "
                  f"{rules.spots.starts} graph flights a point, several hours on 2 cores for every map)."]
    else:
        lines += ["", "## Graph spot checks", "",
                  "Points of each map flown through the ROS 2 graph (`flight-robustness spot`: the nominal, the map's "
                  "edge points where the batch rate crosses the criterion, and the first value past the tolerated "
                  "range) from the map point's own starts, against the batch flights from the same starts.", "",
                  *spot_table(spots)]
    if sag and sag.get("dfbc") and sag.get("gcnet"):
        lines += ["", "## Claim 5 said as it is: the DFBC's first failing alpha against battery sag", "",
                  *sag_section(sag, figdir)]
    if weight:
        lines += ["", "## The earlier search: which gap, on top of the side weight, makes the DFBC fail early", "",
                  "One start per gap (`flight-robustness sweep --controllers dfbc_weight`); the sag curve above "
                  "replaces it for battery sag.", "", *weight_section(weight)]
    if merged:
        f = (lambda v, fmt: "-" if v is None else format(v, fmt))
        lines += ["", "## Every point", "", "Success: pooled rate [95% Wilson interval]; spread: the lowest and highest "
                  "seed set's rate. Arrival: hover, the median time the hold begins; track, the median time of the 4th "
                  "lap (seed set 0). Final error: hover, the distance from the target at the end; DFBC, its largest "
                  "distance from the reference.", "",
                  "| controller | axis | value | n | success | spread of sets | crash / saturation / offset / no reach "
                  "| arrival median [s] | energy median | final error median [m] |",
                  "|---|---|---|---|---|---|---|---|---|---|"]
        for p in sorted(merged, key=lambda p: (p["controller"], p["axis"], p["value"])):
            o = p["outcomes"]
            lines.append(f"| {p['controller']} | {p['axis']} | {p['value']:g} | {p['n']} | {rate_text(p)} | "
                         f"{_pct(min(p['set_rates']))}-{_pct(max(p['set_rates']))}% | "
                         f"{o['crash']} / {o['saturation']} / {o['offset']} / {o['no_reach']} | "
                         f"{f(p['arrival_median_s'], '.2f')} | {f(p['energy_median'], '.2f')} | "
                         f"{f(p['final_error_median_m'], '.3f')} |")
    path = reports / "robustness_maps.md"
    path.write_text("\n".join(lines) + "\n")
    return path
