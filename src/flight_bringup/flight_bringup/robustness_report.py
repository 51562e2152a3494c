"""``reports/robustness_maps.md``: the robustness maps of ``flight-robustness sweep`` as heatmaps
(success and energy per controller and gap axis) and the tolerated range of each axis per
controller."""
from __future__ import annotations

from pathlib import Path

import numpy as np

#: success fraction a point needs to count as tolerated
THRESHOLD = 0.9


def _grid(points: list[dict], key: str, controllers: list[str], axis: str, values: list[float]) -> np.ndarray:
    g = np.full((len(controllers), len(values)), np.nan)
    for p in points:
        if p["axis"] == axis and p["controller"] in controllers and p["value"] in values:
            v = p.get(key)
            g[controllers.index(p["controller"]), values.index(p["value"])] = np.nan if v is None else v
    return g


def heatmaps(points: list[dict], path: Path, key: str, title: str, cmap: str, vmin=None, vmax=None) -> Path:
    """One row of cells per controller, one panel per axis."""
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
        g = _grid(points, key, controllers, name, values)
        im = ax.imshow(g, aspect="auto", cmap=cmap, vmin=vmin, vmax=vmax)
        ax.set_xticks(range(len(values)), [f"{v:g}" for v in values], fontsize=8)
        ax.set_yticks(range(len(controllers)), controllers, fontsize=8)
        ax.set_title(f"{a.label} [{a.unit}]" if a.unit else a.label, fontsize=9)
        for i in range(g.shape[0]):
            for j in range(g.shape[1]):
                if np.isfinite(g[i, j]):
                    ax.text(j, i, f"{100 * g[i, j]:.0f}" if key == "success" else f"{g[i, j]:.2f}",
                            ha="center", va="center", fontsize=7)
        fig.colorbar(im, ax=ax, fraction=0.025, pad=0.01)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 0.985))   # room for the title above the first panel
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def tolerated_table(points: list[dict]) -> list[str]:
    from .robustness_points import tolerated
    from quad_sim.gaps import AXES

    controllers = sorted({p["controller"] for p in points})
    axes = [a for a in AXES if any(p["axis"] == a for p in points)]
    lines = ["| axis | " + " | ".join(controllers) + " |", "|---|" + "---|" * len(controllers)]
    for name in axes:
        a = AXES[name]
        cells = []
        for c in controllers:
            swept = sorted(p["value"] for p in points if p["controller"] == c and p["axis"] == name)
            r = tolerated(points, c, name, THRESHOLD)
            if not swept:
                cells.append("not swept")
            elif r is None:
                cells.append("fails at nominal")
            else:
                # an end at the sweep's own end is marked +: tolerated at least that far
                lo = f"{r[0]:g}" + ("+" if r[0] == swept[0] and r[0] != AXES[name].nominal else "")
                hi = f"{r[1]:g}" + ("+" if r[1] == swept[-1] and r[1] != AXES[name].nominal else "")
                cells.append(f"{lo} .. {hi}")
        lines.append(f"| {a.label} [{a.unit}] | " + " | ".join(cells) + " |")
    return lines


def adaptive_gain(points: list[dict]) -> list[str]:
    """Where the adaptive network's moment input helps: per axis, the values where its success
    and the nominal network's differ."""
    from quad_sim.gaps import AXES

    by = {(p["controller"], p["axis"], p["value"]): p for p in points}
    rows = []
    for name in AXES:
        vals = [v for v in AXES[name].values if ("hover_nominal", name, v) in by and ("hover_adaptive", name, v) in by]
        if not vals:
            continue
        cells = []
        for v in vals:
            a, nm = by[("hover_adaptive", name, v)], by[("hover_nominal", name, v)]
            if a["success"] != nm["success"]:
                cells.append(f"{v:g}: {100 * a['success']:.0f} / {100 * nm['success']:.0f}")
        rows.append(f"| {AXES[name].label} [{AXES[name].unit}] | " + (", ".join(cells) or "the same everywhere") + " |")
    if not rows:
        return []
    return ["| axis | where they differ, value: adaptive / nominal success [%] |", "|---|---|", *rows]


def weight_section(points: list[dict], figdir: Path) -> list[str]:
    """The fifth claim's search (``flight-robustness sweep --controllers dfbc_weight``): per gap
    on top of the side weight, the DFBC's largest finishing alpha and how the first failing
    alpha fails, with a bar chart beside the paper's alpha 1.05."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from quad_sim.gaps import AXES

    pts = sorted(points, key=lambda p: (list(AXES).index(p["axis"]), p["value"]))
    rows = ["| gap on top of the side weight | largest alpha that finishes | first failure | its most saturated rotor: "
            "at w_max for (longest stretch) | share of that flight at w_max |",
            "|---|---|---|---|---|"]
    for p in pts:
        fail = next((f for f in p["flights"] if f["alpha"] == p["first_failed_alpha"]), None)
        gap = "none (the weight alone)" if p["value"] == AXES[p["axis"]].nominal else AXES[p["axis"]].describe(p["value"])
        rows.append(f"| {gap} | {p['largest_finished_alpha'] if p['largest_finished_alpha'] is not None else '-'} | "
                    + (f"alpha {fail['alpha']:g}: {fail['outcome']} | rotor {fail['longest_at_limit_rotor']}: "
                       f"{fail['longest_at_limit_s']:.2f} s | {100 * max(fail['rotor_at_limit_fraction']):.0f}% |"
                       if fail else "none up to the sweep's end | - | - |"))
    labels = [("weight alone" if p["value"] == AXES[p["axis"]].nominal else AXES[p["axis"]].describe(p["value"]))
              for p in pts]
    best = [p["largest_finished_alpha"] or 0.0 for p in pts]
    fig, ax = plt.subplots(figsize=(8, 0.35 * len(pts) + 1.2))
    ax.barh(range(len(pts)), best, color=["tab:red" if b <= 1.1 else "tab:blue" for b in best])
    ax.axvline(1.05, color="k", ls="--", lw=1, label="paper: DFBC crashed at alpha 1.05")
    ax.set_yticks(range(len(pts)), labels, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel("largest DFBC alpha that finishes 4 laps (batch simulator, perfect sensing)")
    ax.set_xlim(0.6, max(best + [1.2]) + 0.1)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(figdir / "weight_alpha.png", dpi=110)
    plt.close(fig)
    return rows + ["", "![weight_alpha](robustness_maps/weight_alpha.png)", ""]


def spot_table(spots: list[dict]) -> list[str]:
    """The graph spot checks: per map point, the batch and the graph verdicts and figures."""
    from .robustness_spot import SPOT_TOLERANCE, spot_agree

    f = (lambda v, fmt: "-" if v is None else format(v, fmt))
    agree = sum(spot_agree(r)[0] for r in spots)
    tol = "; ".join(f"{k}: {a:g} or {100 * rel:g}%" for k, (a, rel) in SPOT_TOLERANCE.items())
    rows = [f"{agree} of {len(spots)} spot checks agree (the same success and crash verdicts, and the figures within "
            f"tolerance when both succeed: {tol}, whichever is larger).", "",
            "| controller | axis | value | point | batch | graph | batch figures | graph figures | agree |",
            "|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(spots, key=lambda r: (r["controller"], r["axis"], r["value"])):
        b, g = r["batch"], r["graph"]

        def figs(x):
            if "final_error_m" in x:
                return f"final error {f(x['final_error_m'], '.3f')} m"
            return f"lap 4 {f(x.get('lap_s'), '.2f')} s, E {f(x.get('energy'), '.2f')}"

        verdict = (lambda x: "crash" if x["crashed"] else ("success" if x["success"] else "fail"))
        rows.append(f"| {r['controller']} | {r['axis']} | {r['value']:g} | {r.get('role', '-')} | {verdict(b)} | "
                    f"{verdict(g)} | {figs(b)} | {figs(g)} | {'yes' if spot_agree(r)[0] else '**no**'} |")
    return rows


def write_report(points: list[dict], reports: Path, spots: list[dict] | None = None) -> Path:
    """The report and its figures under ``reports``; -> the page."""
    from .robustness_flights import WEIGHT_CONTROLLER
    from quad_sim.gaps import AXES

    weight = [p for p in points if p["controller"] == WEIGHT_CONTROLLER]
    points = [p for p in points if p["controller"] != WEIGHT_CONTROLLER]
    reports.mkdir(parents=True, exist_ok=True)
    figdir = reports / "robustness_maps"
    figdir.mkdir(exist_ok=True)
    lines = ["# Robustness maps: how large a reality gap each controller survives", "",
             "Made by `flight-robustness sweep` / `flight-robustness report --reports reports` (batch simulator, "
             "graph's 500 Hz control; the gap axes and their plants: `quad_sim.gaps`; method and limits: "
             "`flight_bringup.robustness`)."]
    if not points:
        lines += ["", "No points yet: run `flight-robustness sweep`."]
    else:
        n = sorted({p["n"] for p in points})
        lines += ["", f"{len(points)} points, {', '.join(map(str, n))} flights each (hover: initial states; track: "
                  f"start positions). Tolerated range: the values around the nominal where at least "
                  f"{100 * THRESHOLD:.0f}% of the flights succeed (hover: reach and hold the target; track_adaptive: "
                  "4 laps without a crash; DFBC: the laps flown without a crash and within 0.5 m of the reference); "
                  "a + marks an end at the sweep's own end (tolerated at least that far). Mocap latency and sensor "
                  "noise fly in the graph's own loop with the EKF and the moment estimator (hover networks only); "
                  "the other axes in the batch simulator on the true state, the adaptive networks' moment input "
                  "through the estimator's filter.", "", *tolerated_table(points), ""]
        gain = adaptive_gain(points)
        if gain:
            lines += ["Where the moment input helps: the adaptive hover network against the nominal one at the same "
                      "gap.", "", *gain, ""]
        heatmaps(points, figdir / "success.png", "success", "success fraction (%)", "RdYlGn", 0.0, 1.0)
        heatmaps(points, figdir / "energy.png", "energy_median", "median energy (integral of ||u||^2, s)", "viridis")
        lines += ["![success](robustness_maps/success.png)", "", "![energy](robustness_maps/energy.png)"]
    if spots:
        lines += ["", "## Graph spot checks", "",
                  "Points of each map flown through the ROS 2 graph (`flight-robustness spot`: one safe, one at "
                  "the edge of the tolerated range, one past it) against the batch point from the same start.", "",
                  *spot_table(spots)]
    if weight:
        lines += ["", "## The fifth claim: which gap, on top of the side weight, makes the DFBC fail early", "",
                  "The paper's DFBC crashed with the side weight at alpha 1.05 with sustained rpm saturation of one "
                  "propeller; ours, on the ideal plant with the weight, finishes to alpha "
                  f"{next((p['largest_finished_alpha'] for p in weight if p['value'] == AXES[p['axis']].nominal), '?')} "
                  "in the batch simulator. Each row flies the DFBC with the weight plus one gap at alpha 0.70, 0.75, .. 1.75 "
                  "(`flight-robustness sweep --controllers dfbc_weight`; finished: 4 laps, no crash, never 0.5 m off "
                  "the reference). Only the plant changes; the DFBC keeps its gains and model.", "",
                  *weight_section(weight, figdir)]
    if points:
        f = (lambda v, fmt: "-" if v is None else format(v, fmt))
        lines += ["", "## Every point", "", "Arrival: hover, the median time the hold begins; track, the median time "
                  "of the 4th lap. Final error: hover, the distance from the target at the end; DFBC, its largest "
                  "distance from the reference (its start spread of up to 5 cm included).", "",
                  "| controller | axis | value | success | crashes | arrival median [s] | energy median | final error median [m] |",
                  "|---|---|---|---|---|---|---|---|"]
        for p in sorted(points, key=lambda p: (p["controller"], p["axis"], p["value"])):
            lines.append(f"| {p['controller']} | {p['axis']} | {p['value']:g} | {100 * p['success']:.0f}% | {p['crashes']} | "
                         f"{f(p['arrival_median_s'], '.2f')} | {f(p['energy_median'], '.2f')} | "
                         f"{f(p['final_error_median_m'], '.3f')} |")
    path = reports / "robustness_maps.md"
    path.write_text("\n".join(lines) + "\n")
    return path
