"""Report of any recorded flights: summary table, views, energy, rotor commands, moments."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence


from quad_model import load_params
from quad_model.frames import body_velocity

from . import plots
from .bag_reader import Flight, read_flight
from .summary import summarize_bag


def measured_vs_modeled(f: Flight):
    """(t, M_measured, M_model) with the 16 Hz zero-phase filter of SPEC 4, or None."""
    from state_estimator.moment_estimator import offline_moment_estimate

    if f.imu is None or f.rotors is None or f.truth is None or len(f.imu) < 50:
        return None
    n = min(len(f.imu), len(f.rotors), len(f.truth))
    t = f.imu.t[:n]
    vb = body_velocity(f.truth.v[:n, 6:9], f.truth.v[:n, 3:6])
    try:
        s = offline_moment_estimate(t, f.imu.v[:n, 3:6], f.rotors.v[:n], vb, load_params())
    except ValueError:
        return None
    return t, s[1], s[2]


def report(bags: Sequence[str | Path], out: str | Path, title: str = "flight report") -> Path:
    """Write out/report.md and PNGs for the given bags; returns the report path."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    from tqdm import tqdm

    # reading is what takes the time: a bar over the bags (a line per 10 s in a log)
    flights, sums = [], []
    for b in tqdm(bags, desc="reading bags", unit="bag", leave=False, disable=len(bags) < 2):
        flights.append(read_flight(b))
        sums.append(summarize_bag(b))
    labels = [Path(b).name for b in bags]
    lines = [f"# {title}", "", "| flight | end | sim s | energy | saturated | EKF pos RMSE [cm] | final position |",
             "|---|---|---|---|---|---|---|"]
    for lab, s in zip(labels, sums):
        est = s.get("estimator", {})
        end = f"crash ({s['crash_reason']})" if s["crashed"] else s["end"]
        lines.append(f"| {lab} | {end} | {s.get('sim_time_s')} | {s.get('energy', float('nan')):.3f} | "
                     f"{100 * s.get('saturated_fraction', float('nan')):.1f}% | "
                     f"{100 * est.get('position_rmse_m', float('nan')):.2f} | {s.get('final_position')} |")
    figs = [plots.top_down(flights, labels, out / "top_down.png"),
            plots.side_view(flights, labels, out / "side_view.png"),
            plots.energy_over_time(flights, labels, [[] for _ in flights], out / "energy.png"),
            plots.rotor_commands(flights, labels, out / "rotor_commands.png")]
    mm = measured_vs_modeled(flights[0])
    if mm is not None:
        figs.append(plots.moments(*mm, out / "moments.png", title=f"measured vs modeled moments: {labels[0]}"))
    lines += [""] + [f"![{p.stem}]({p.name})" for p in figs]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path
