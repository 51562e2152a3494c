"""Checks and summaries of a trajectory dataset: finer-grid re-solves, terminal conditions, plots.

Open-loop replay of an optimal u is no accuracy check (the attitude dynamics are unstable,
FINDINGS.md), so accuracy is judged against the same problem on a finer grid, started from the
stored solution interpolated so that the re-solve stays in the same local optimum.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from .dataset import DatasetError, load_trajectories, read_manifest
from .scenario_info import manifest_vehicle
from .scenarios import load_ocp_scenario

ENERGY_TOLERANCE = 0.002  # relative energy difference to the 2N solution (issue 3 goal: 0.2%)


def _scenario_of(manifest: dict):
    """The scenario as recorded in the manifest (box from the manifest, the rest from the YAML)."""
    # the region only changes where x0 were drawn; the vehicle is the one it was solved for
    sc = load_ocp_scenario(manifest["scenario"], vehicle=manifest_vehicle(manifest)[0])
    box = manifest.get("box")
    if box is not None and sc.box_dict() != box:
        raise DatasetError(f"the sampling box of scenario {sc.name!r} changed since the dataset was made")
    return sc


def terminal_check(path: str | os.PathLike, tol: float = 1e-6) -> dict[str, Any]:
    """Residual of the target conditions at T for every converged trajectory of a dataset."""
    manifest = read_manifest(path)
    sc = _scenario_of(manifest)
    from .ocp import EnergyOptimalOCP   # CasADi: summaries work without it (core install)

    ocp = EnergyOptimalOCP(sc, 2)  # only its target residual is used: a tiny grid is cheap
    tr = load_trajectories(path, "all", only_success=True)
    res = np.array([np.max(np.abs(ocp.terminal_residual(x[-1], u[-1]))) for x, u in zip(tr["x"], tr["u"])])
    worst = int(np.argmax(res)) if len(res) else -1
    return {"n_checked": int(len(res)), "n_failed": int(np.sum(res > tol)), "tol": tol,
            "max_residual": float(res.max()) if len(res) else 0.0,
            "worst_traj_id": int(tr["traj_id"][worst]) if worst >= 0 else None}


def finer_grid_check(path: str | os.PathLike, sample: int = 20, factor: int = 2, seed: int = 0) -> dict[str, Any]:
    """Re-solve ``sample`` converged trajectories with factor*N intervals; relative energy differences."""
    if sample < 1 or factor < 2:
        raise DatasetError(f"need sample >= 1 and factor >= 2, got sample={sample}, factor={factor}")
    manifest = read_manifest(path)
    sc = _scenario_of(manifest)
    tr = load_trajectories(path, "all", only_success=True)
    if len(tr["traj_id"]) == 0:
        raise DatasetError(f"{path}: no converged trajectory to validate")
    rng = np.random.default_rng(seed)
    pick = np.sort(rng.choice(len(tr["traj_id"]), size=min(sample, len(tr["traj_id"])), replace=False))
    from .ocp import EnergyOptimalOCP

    fine = EnergyOptimalOCP(sc, int(manifest["N"]) * factor)
    rel, dT, ok = [], [], 0
    for i in pick:
        sol = fine.solve_from_guess(tr["x0"][i], fine.guess_from_trajectory(tr["x"][i], tr["u"][i], tr["T"][i]))
        if not sol.success:
            sol = fine.solve(tr["x0"][i])
        if sol.success:
            ok += 1
            rel.append((tr["energy"][i] - sol.energy) / sol.energy)
            dT.append(tr["T"][i] - sol.T)
    rel_a = np.abs(np.array(rel))
    return {"n_resolved": int(len(pick)), "n_converged_fine": ok, "N": int(manifest["N"]), "N_fine": fine.N,
            "traj_ids": [int(tr["traj_id"][i]) for i in pick],
            "energy_rel_diff_mean": float(np.mean(rel)) if rel else None,
            "energy_rel_diff_max_abs": float(rel_a.max()) if rel else None,
            "energy_rel_diff_median_abs": float(np.median(rel_a)) if rel else None,
            "T_diff_max_abs_s": float(np.max(np.abs(dT))) if dT else None,
            "frac_within_tolerance": float(np.mean(rel_a <= ENERGY_TOLERANCE)) if rel else 0.0}


def validate_dataset(path: str | os.PathLike, sample: int = 20, factor: int = 2, tol: float = 1e-6) -> dict:
    """Both checks; ``passed`` when every terminal residual is within tol and every re-solved
    energy lies within ENERGY_TOLERANCE of the finer grid's."""
    term = terminal_check(path, tol)
    fine = finer_grid_check(path, sample, factor)
    passed = term["n_failed"] == 0 and fine["n_converged_fine"] == fine["n_resolved"] \
        and fine["frac_within_tolerance"] == 1.0
    text = (f"terminal conditions: {term['n_checked'] - term['n_failed']}/{term['n_checked']} within {tol:g} "
            f"(max residual {term['max_residual']:.2e})\n"
            f"re-solve at N={fine['N_fine']} (dataset N={fine['N']}): {fine['n_converged_fine']}/{fine['n_resolved']} "
            f"converged; |energy difference| median {100 * (fine['energy_rel_diff_median_abs'] or 0):.4f}%, "
            f"max {100 * (fine['energy_rel_diff_max_abs'] or 0):.4f}% (goal {100 * ENERGY_TOLERANCE:g}%), "
            f"max |dT| {fine['T_diff_max_abs_s'] or 0:.4f} s\n"
            f"{'PASSED' if passed else 'FAILED'}")
    return {"terminal": term, "finer_grid": fine, "passed": passed, "text": text}


def _stats(a: np.ndarray) -> dict[str, float]:
    if len(a) == 0:
        return {}
    q = np.percentile(a, [1, 50, 99])
    return {"mean": float(a.mean()), "std": float(a.std()), "min": float(a.min()), "p1": float(q[0]),
            "median": float(q[1]), "p99": float(q[2]), "max": float(a.max())}


def summarize_dataset(path: str | os.PathLike, plots: str | os.PathLike | None = None,
                      n_examples: int = 5) -> dict[str, Any]:
    """Counts, convergence, statuses, T/energy statistics; PNGs of histograms and a few trajectories."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    manifest = read_manifest(path)
    allt = load_trajectories(path, "all", only_success=False)
    ok = allt["success"]
    statuses, counts = np.unique(allt["status"], return_counts=True)
    timing = manifest.get("timing", {})
    n = int(len(ok))
    report = {"scenario": manifest["scenario"], "N": manifest["N"], "count": manifest["count"],
              "n_done": n, "n_success": int(ok.sum()), "converged_fraction": float(ok.mean()) if n else 0.0,
              "statuses": {str(s): int(c) for s, c in zip(statuses, counts)},
              "T_s": _stats(allt["T"][ok]), "energy": _stats(allt["energy"][ok]),
              "solve_s_per_traj": (timing.get("solve_s", 0.0) / n) if n else None,
              "iterations_per_traj": (timing.get("iterations", 0) / n) if n else None}
    out = Path(plots) if plots is not None else path / "summary"
    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    ax[0].hist(allt["T"][ok], bins=60)
    ax[0].set_xlabel("T [s]")
    ax[1].hist(allt["energy"][ok], bins=60)
    ax[1].set_xlabel("energy  integral ||u||^2 dt [s]")
    for a in ax:
        a.set_ylabel("trajectories")
    fig.suptitle(f"{manifest['scenario']}: {int(ok.sum())} converged of {n}")
    fig.tight_layout()
    fig.savefig(out / "histograms.png", dpi=110)
    plt.close(fig)
    idx = np.flatnonzero(ok)[:n_examples]
    fig, ax = plt.subplots(2, 2, figsize=(11, 7))
    for i in idx:
        t, x, u = allt["t"][i], allt["x"][i], allt["u"][i]
        ax[0, 0].plot(x[:, 1], x[:, 0])
        ax[0, 0].plot(x[0, 1], x[0, 0], "ko", ms=3)
        ax[0, 1].plot(t, -x[:, 2])
        ax[1, 0].plot(t, np.degrees(x[:, 6]), "-", t, np.degrees(x[:, 7]), "--")
        ax[1, 1].plot(t, u)
    ax[0, 0].set(xlabel="y [m] (east)", ylabel="x [m] (north)", title="top view")
    ax[0, 0].axis("equal")
    ax[0, 1].set(xlabel="t [s]", ylabel="altitude -z [m]")
    ax[1, 0].set(xlabel="t [s]", ylabel="roll (-), pitch (--) [deg]")
    ax[1, 1].set(xlabel="t [s]", ylabel="u [-]")
    fig.suptitle(f"{manifest['scenario']}: example trajectories")
    fig.tight_layout()
    fig.savefig(out / "trajectories.png", dpi=110)
    plt.close(fig)
    report["plots"] = [str(out / "histograms.png"), str(out / "trajectories.png")]
    fmt = lambda d: ", ".join(f"{k} {v:.3f}" for k, v in d.items())  # noqa: E731
    report["text"] = (f"{report['scenario']} N={report['N']}: {n}/{report['count']} done, "
                      f"{report['n_success']} converged ({100 * report['converged_fraction']:.2f}%)\n"
                      f"statuses: {report['statuses']}\nT [s]: {fmt(report['T_s'])}\n"
                      f"energy: {fmt(report['energy'])}\n"
                      f"solve time per trajectory {report['solve_s_per_traj'] or 0:.3f} s, "
                      f"iterations {report['iterations_per_traj'] or 0:.1f}\nplots: {', '.join(report['plots'])}")
    return report


__all__ = ["finer_grid_check", "summarize_dataset", "terminal_check", "validate_dataset"]
