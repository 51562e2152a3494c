"""Matplotlib figures of flights (PNG). Views are drawn the way people look at a NED track:
top-down with north (x) up and east (y) right; side view as height (-z) over x."""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .bag_reader import Flight  # noqa: E402
from .metrics import energy_curve  # noqa: E402
from .summary import normalized_commands  # noqa: E402


def _save(fig, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _crash_mark(ax, flight: Flight, xy: tuple[int, int] | None, color) -> None:
    crash = flight.event("crash")
    if crash and flight.truth is not None and xy is not None:
        p = flight.truth.v[-1]
        ax.plot(p[xy[1]], p[xy[0]], "x", color=color, ms=10, mew=2)


def top_down(flights: Sequence[Flight], labels: Sequence[str], path: Path, corners: np.ndarray | None = None,
             title: str = "top-down view") -> Path:
    """x (north, up) against y (east, right) of every flight; corners marked; crashes as x."""
    fig, ax = plt.subplots(figsize=(6, 5.5))
    for i, (f, lab) in enumerate(zip(flights, labels)):
        if f.truth is None:
            continue
        c = f"C{i % 10}"
        ax.plot(f.truth.v[:, 1], f.truth.v[:, 0], color=c, lw=1.0, label=lab)
        _crash_mark(ax, f, (0, 1), c)
    if corners is not None:
        ax.plot(corners[:, 1], corners[:, 0], "ks", ms=6, mfc="none", label="waypoints")
    ax.set_xlabel("y east [m]")
    ax.set_ylabel("x north [m]")
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.set_title(title)
    ax.legend(fontsize=7, loc="best")
    return _save(fig, path)


def side_view(flights: Sequence[Flight], labels: Sequence[str], path: Path, title: str = "side view") -> Path:
    """Height above the floor (-z) over x."""
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for i, (f, lab) in enumerate(zip(flights, labels)):
        if f.truth is not None:
            ax.plot(f.truth.v[:, 0], -f.truth.v[:, 2], color=f"C{i % 10}", lw=1.0, label=lab)
    ax.set_xlabel("x north [m]")
    ax.set_ylabel("height -z [m]")
    ax.grid(alpha=0.3)
    ax.set_title(title)
    ax.legend(fontsize=7)
    return _save(fig, path)


def altitude_over_time(flights: Sequence[Flight], labels: Sequence[str], path: Path, title: str = "altitude") -> Path:
    fig, ax = plt.subplots(figsize=(7, 3.2))
    for i, (f, lab) in enumerate(zip(flights, labels)):
        if f.truth is not None:
            ax.plot(f.truth.t, -f.truth.v[:, 2], color=f"C{i % 10}", lw=1.0, label=lab)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("height -z [m]")
    ax.grid(alpha=0.3)
    ax.set_title(title)
    ax.legend(fontsize=7)
    return _save(fig, path)


def energy_over_time(flights: Sequence[Flight], labels: Sequence[str], laps: Sequence[Sequence[float]],
                     path: Path, title: str = "energy over time") -> Path:
    """E(t) of every flight with a dot at each lap end; crashed flights end with an x."""
    fig, ax = plt.subplots(figsize=(7, 4))
    for i, (f, lab, lap) in enumerate(zip(flights, labels, laps)):
        u = normalized_commands(f)
        if u is None:
            continue
        t = f.cmd.t - f.cmd.t[0]
        e = energy_curve(f.cmd.t, u)
        c = f"C{i % 10}"
        ax.plot(t, e, color=c, lw=1.2, label=lab)
        if len(lap):
            ax.plot(lap, np.interp(lap, t, e), "o", color=c, ms=4)
        if f.event("crash"):
            ax.plot(t[-1], e[-1], "x", color=c, ms=9, mew=2)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("E = int ||u||^2 dt")
    ax.grid(alpha=0.3)
    ax.set_title(title)
    ax.legend(fontsize=7, ncol=2)
    return _save(fig, path)


def rotor_commands(flights: Sequence[Flight], labels: Sequence[str], path: Path, t_max: float | None = None,
                   title: str = "normalized rotor commands") -> Path:
    """u_1..u_4 over time, one panel per flight, so saturation shows."""
    fig, axes = plt.subplots(len(flights), 1, figsize=(7, 2.2 * len(flights)), sharex=True, squeeze=False)
    for ax, f, lab in zip(axes[:, 0], flights, labels):
        u = normalized_commands(f)
        if u is None:
            continue
        t = f.cmd.t - f.cmd.t[0]
        for j in range(4):
            ax.plot(t, u[:, j], lw=0.6, label=f"u{j + 1}")
        ax.set_ylim(-0.05, 1.05)
        ax.set_ylabel("u")
        ax.set_title(lab, fontsize=9)
        ax.grid(alpha=0.3)
        if t_max:
            ax.set_xlim(0, t_max)
    axes[0, 0].legend(fontsize=7, ncol=4)
    axes[-1, 0].set_xlabel("t [s]")
    fig.suptitle(title)
    return _save(fig, path)


def box_plot(groups: dict[str, Sequence[float]], ylabel: str, path: Path, title: str) -> Path:
    fig, ax = plt.subplots(figsize=(6, 3.8))
    names = list(groups)
    data = [[v for v in groups[n] if np.isfinite(v)] for n in names]
    ax.boxplot(data, tick_labels=names, showmeans=True)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, axis="y")
    ax.set_title(title)
    plt.setp(ax.get_xticklabels(), rotation=15, fontsize=8)
    return _save(fig, path)


def moments(t: np.ndarray, measured: np.ndarray, modeled: np.ndarray, path: Path,
            title: str = "measured vs modeled moments") -> Path:
    fig, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
    for i, (ax, name) in enumerate(zip(axes, ("Mx", "My", "Mz"))):
        ax.plot(t, measured[:, i], lw=0.8, label="measured (16 Hz zero-phase)")
        ax.plot(t, modeled[:, i], lw=0.8, label="modeled")
        ax.set_ylabel(f"{name} [N m]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(title)
    return _save(fig, path)
