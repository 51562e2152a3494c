"""gcnet-ship: put a trained, exported and evaluated model into gcnet_controller/models/.

  gcnet-ship --name hover_nominal --run runs/hover_nominal --eval runs/eval/hover_nominal \\
             [--sweep runs/sweep/hover_nominal_*] [--commands commands.txt]

Copies <run>/<scenario>.onnx to models/<name>.onnx, the loss curve and evaluation figure to
models/<name>_loss.png and models/<name>_eval.png, writes the model as C beside it
(models/<name>.h, models/<name>.c: ``gcnet-export --c``) and the model card models/<name>.md:
dataset size, training time, test MSE (against the paper's 3e-4, with test MSE against
dataset size when sweep runs are given), the closed-loop figures, the C export's operation
counts, bytes and estimated flight-controller times, and the exact commands.

  gcnet-ship --name hover_nominal --c-only

writes the C files of a shipped model again and rewrites its card's C section in place
(the rest of the card untouched; what ``tests/unit/test_c_export.py`` holds the committed files to).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
from pathlib import Path

from .core_install import training_command
from .evaluate import unsolved_text
from .train_config import LOSS_CURVE, RESULT

PAPER_MSE = 3e-4
SOURCE_TEXT = {
    "test-split": "test-split = the test trajectories of the shards the model was trained on",
    "later-shards": "later-shards = every trajectory of the shards the growing dataset wrote after "
                    "the training snapshot",
    "fresh": "fresh = uniform in the scenario box with another seed, solved with the same OCP",
    "other-dataset": "other-dataset = every trajectory of a dataset of the full box (its own seed) "
                     "that the model never trained on",
}


def default_models_dir() -> Path:
    import gcnet_controller

    return Path(gcnet_controller.__file__).resolve().parent / "models"


def plot_size_curve(points: list[tuple[int, float]], path: Path, title: str) -> None:
    """Test MSE against the number of training trajectories (log-log)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = sorted(points)
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.loglog([p[0] for p in pts], [p[1] for p in pts], "o-")
    ax.axhline(PAPER_MSE, color="gray", ls="--", label="paper 3e-4")
    ax.set_xlabel("training trajectories")
    ax.set_ylabel("best test MSE")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


C_BEGIN = "<!-- C export: written by gcnet-ship (--c-only rewrites it); do not edit -->"
C_END = "<!-- end of the C export -->"


def c_section(name: str, models_dir: Path) -> list[str]:
    """Write models/<name>.h and .c from models/<name>.onnx -> the card's lines about them."""
    from gcnet_controller.c_export import export

    ex = export(models_dir / f"{name}.onnx")
    ex.write(models_dir)
    cost = ex.costs()
    n_in, fn = ex.net.n_in, ex.macro.lower()
    acts = ", ".join(f"{v} {k}" for k, v in cost["activations"].items())
    sig = ("; the sigmoid is ONNX Runtime's rational approximation, 10 multiply-adds and a division"
           if "sigmoid" in cost["activations"] else "")
    lines = [C_BEGIN, "## On a flight controller (C export)", "",
             f"`{name}.h` and `{name}.c` beside this card are the graph as C99, made by "
             f"`gcnet-export --c {name}.onnx --out DIR`: `void {fn}(const float x[{n_in}], float u[4])` "
             f"(the raw state in, as above; u in [0, 1]) and `void {fn}_rpm(const float x[{n_in}], "
             f"float rpm[4])`. No allocation, no state, only `<math.h>`; with fused multiply-adds "
             f"(`-DGCNET_USE_FMA=1`) ONNX Runtime's outputs bit for bit, without within 1e-5 "
             f"(`tests/unit/test_c_export.py`). The header lists every input with its unit and frame.", "",
             "| one call | |", "|---|---|",
             f"| multiply-adds | {cost['multiply_adds']:,} (the worst case: a layer skips its zero inputs, "
             f"about half of them after a ReLU) |",
             f"| other operations | {cost['other_flops']:,} adds and elementwise, {acts}{sig} |",
             f"| flash | {cost['flash_bytes']:,} bytes of weights (`static const float`), plus the code |",
             f"| RAM | {cost['stack_bytes']:,} bytes of stack, no static data |"]
    for cpu, e in cost["estimates"].items():
        lo, hi = e["cycles_per_madd"]
        t_lo, t_hi = e["us_low"], e["us_high"]
        span = (f"{t_lo / 1000:.2f}-{t_hi / 1000:.2f} ms" if t_hi >= 1000 else f"{t_lo:.0f}-{t_hi:.0f} us")
        lines.append(f"| {cpu}, **estimate** | {span} worst case: {lo:g}-{hi:g} cycles per multiply-add "
                     f"({e['assumes']}); not measured |")
    lines += ["", "The measured time on the ground machine (the node's call, a pure C loop, ONNX Runtime): "
              "`bench/bench_inference.py`.", C_END, ""]
    return lines


def rewrite_c_section(name: str, models_dir: Path) -> Path:
    """gcnet-ship --c-only: the C files again, and the card's C section replaced (or added
    before its Findings / Commands) -> the card path."""
    card = models_dir / f"{name}.md"
    if not (models_dir / f"{name}.onnx").is_file():
        raise FileNotFoundError(f"no shipped model {models_dir / (name + '.onnx')}")
    if not card.is_file():
        raise FileNotFoundError(f"no model card {card}: ship the model first")
    text = card.read_text()
    section = "\n".join(c_section(name, models_dir)) + "\n"   # a blank line before what follows
    if C_BEGIN in text and C_END in text:
        head, rest = text.split(C_BEGIN, 1)
        tail = rest.split(C_END, 1)[1].lstrip("\n")
        text = head + section + tail
    else:
        for marker in ("## Findings", "## Commands that made it"):
            if marker in text:
                head, tail = text.split(marker, 1)
                text = head + section + marker + tail
                break
        else:
            text = text.rstrip("\n") + "\n\n" + section
    card.write_text(text)
    return card


def write_card(name: str, run: Path, eval_dir: Path, models_dir: Path,
               sweep: list[Path], commands: list[str], notes: str = "") -> Path:
    """Ship one model; returns the card path."""
    from .train import load_best   # torch: not needed for --help

    _, rec = load_best(run)
    onnx_src = run / f"{rec['scenario']}.onnx"
    if not onnx_src.is_file():
        raise FileNotFoundError(f"{onnx_src} missing: export the run first (gcnet-export)")
    metrics = json.loads((eval_dir / "metrics.json").read_text())
    result = json.loads((run / RESULT).read_text()) if (run / RESULT).is_file() else {}
    models_dir.mkdir(parents=True, exist_ok=True)
    tmp = models_dir / f".{name}.onnx.tmp"
    shutil.copyfile(onnx_src, tmp)
    os.replace(tmp, models_dir / f"{name}.onnx")
    shutil.copyfile(run / LOSS_CURVE, models_dir / f"{name}_loss.png")
    shutil.copyfile(eval_dir / "report.png", models_dir / f"{name}_eval.png")

    by_ds = rec.get("test_mse_by_dataset") or {}
    # the paper's test set is the full box's: judge on the primary dataset's test split
    mse = float(by_ds.get(rec["data_dir"], rec["test_mse"]))
    reached = mse <= PAPER_MSE
    lim = metrics.get("criteria", {})
    lines = [f"# G&CNet model card: {name}", "",
             f"`{name}.onnx`: scenario `{rec['scenario']}`, variant `{rec['variant']}`, task "
             f"`{rec['task']}`, {rec['n_inputs']} inputs (SPEC order and units, state relative to "
             f"the target{', M_ext in N m appended' if rec['variant'] == 'adaptive' else ''}), "
             f"4 outputs u in [0, 1] (rotor limits `{rec['limits_name']}`). Network "
             f"{rec['n_inputs']}-{'-'.join(map(str, rec['hidden']))}-4, ReLU, sigmoid output; input "
             f"normalization (training-split mean/std) inside the graph. Load it with "
             f"`gcnet_controller.policy.GcnetPolicy.load(model_path('{name}'), "
             f"expect_variant='{rec['variant']}', expect_task='{rec['task']}')`.", "",
             "## Data and training", "",
             f"- dataset manifest sha256 `{rec['manifest_sha256']}` ({rec['data_dir']})",
             *[f"- plus dataset `{e['data_dir']}` (region `{e['region']}`, manifest sha256 "
               f"`{e['manifest_sha256']}`): {e['n_traj_train']} training / {e['n_traj_test']} test "
               f"trajectories" + (f", its training samples {e['repeat']} times in every epoch"
                                  if e.get("repeat", 1) > 1 else "")
               for e in rec.get("extra_datasets", [])],
             f"- {rec['n_traj_train']} training / {rec['n_traj_test']} test trajectories "
             f"(split by trajectory), {rec['n_samples_train']} / {rec['n_samples_test']} samples "
             f"(node and midpoint samples of the N = 100 Hermite-Simpson solutions)",
             f"- training: {rec['epochs_run']} epochs, best at epoch {rec['best_epoch']}, "
             f"{rec['training_time_s'] / 60:.1f} min on {rec['config'].get('threads', 1)} CPU thread(s) "
             f"(a 2-core machine shared with other jobs); stop: {result.get('stop_reason', '?')}",
             f"- Adam lr {rec['config']['lr']:g} with ReduceLROnPlateau (x{rec['config']['lr_factor']}, "
             f"patience {rec['config']['lr_patience']}), batch {rec['config']['batch_size']}, MSE loss, "
             f"seed {rec['config']['seed']}",
             f"- framework versions: {', '.join(f'{k} {v}' for k, v in rec['versions'].items())}", "",
             *(["Test MSE by dataset (best weights): "
                + ", ".join(f"`{k}` {v:.3e}" for k, v in by_ds.items())
                + f"; over all test splits together {float(rec['test_mse']):.3e}.", ""] if len(by_ds) > 1 else []),
             f"**Test MSE {mse:.3e}**{' on the full-box test split' if len(by_ds) > 1 else ''} (paper: 3e-4): "
             + ("goal reached." if reached else
                f"goal NOT reached, {mse / PAPER_MSE:.1f}x the paper's figure; the paper used "
                f"{'100,000' if rec['task'] == 'hover' else '10,000'} trajectories, this model "
                f"{rec['n_traj_train'] + rec['n_traj_test']}. Retrain on a bigger dataset with the "
                f"same commands."), "",
             f"![loss curve]({name}_loss.png)", ""]
    if sweep:
        pts = []
        for s in sweep:
            _, r = load_best(s)   # best.pt exists from the first epoch, result.json only at the end
            pts.append((int(r["n_traj_train"]), float(r["test_mse"])))
        pts.append((int(rec["n_traj_train"]), mse))
        plot_size_curve(pts, models_dir / f"{name}_size.png", f"{name}: test MSE vs dataset size")
        lines += ["Test MSE against dataset size (each run on its own snapshot of the growing "
                  "dataset and its test split; the smaller runs may have a shorter time budget):", "",
                  "| training trajectories | best test MSE |", "|---|---|"]
        lines += [f"| {n} | {m:.3e} |" for n, m in sorted(set(pts))]
        lines += ["", f"![test MSE vs dataset size]({name}_size.png)", ""]
    main = next(iter(metrics["conditions"].values()))
    goals = [f"success {100 * main['success_fraction']:.1f} % (goal >= 99 %: "
             f"{'met' if main['success_fraction'] >= 0.99 else 'NOT met'})",
             f"median energy / optimal {main['energy_ratio_median']:.4f} (goal within 3 %: "
             f"{'met' if abs(main['energy_ratio_median'] - 1) <= 0.03 else 'NOT met'})",
             f"crashes {main['crashes']} of {main['n']} (goal none: "
             f"{'met' if main['crashes'] == 0 else 'NOT met'})"]
    lines += ["## Closed-loop evaluation (offline, quad_model.BatchSimulator)", "",
              f"**Issue goals, {next(iter(metrics['conditions']))}:** " + "; ".join(goals) + ".", "",
              f"{metrics['n_held_out']} held-out initial states never seen in training "
              f"({', '.join(f'{v} {k}' for k, v in metrics['sources'].items())}: "
              + "; ".join(SOURCE_TEXT[k] for k in metrics["sources"] if k in SOURCE_TEXT)
              + f"). RK4 at 1 ms, policy every step, problem frame (target at "
              f"the origin), crash rules: floor {lim.get('crash_rules', {}).get('ground_z')} m below "
              f"the target, arena half-size {lim.get('crash_rules', {}).get('arena_half_size')} m, "
              f"tilt > 80 deg for 0.1 s.", "",
              ("Success: within 0.1 m, 0.1 m/s and 5 deg of the hover target by T_opt + 2 s and "
               "until the end of the flight (T_opt_max + 4 s)." if rec["task"] == "hover" else
               "Success: passes through the 0.1 m sphere around the waypoint with yaw and velocity "
               "direction within 5 deg of pi/4."), "",
              "| condition | success | crashes | energy over [0, T_opt] / optimal: median (p5-p95) "
              "| arrival / T_opt median |", "|---|---|---|---|---|"]
    for label, s in metrics["conditions"].items():
        lines.append(f"| {label} | {100 * s['success_fraction']:.1f} % | {s['crashes']} | "
                     f"{s['energy_ratio_median']:.4f} ({s['energy_ratio_p05']:.3f}-{s['energy_ratio_p95']:.3f}) | "
                     f"{s['arrival_ratio_median']:.3f} |")
    if metrics.get("by_source"):
        srcs = list(metrics["sources"])
        lines += ["", "Success by kind of held-out state (success, crashes):", "",
                  "| condition | " + " | ".join(f"{k} ({metrics['sources'][k]})" for k in srcs) + " |",
                  "|---|" + "---|" * len(srcs)]
        for label, per in metrics["by_source"].items():
            lines.append(f"| {label} | " + " | ".join(
                f"{100 * per[k]['success_fraction']:.1f} %, {per[k]['crashes']}" for k in srcs) + " |")
    if metrics.get("unsolved_draws"):
        lines += ["", unsolved_text(metrics["unsolved_draws"], next(iter(metrics["conditions"])))]
    lines += ["", "Position error at the end of the flight (hover: after T_opt_max + 4 s) or at the "
              "closest approach (waypoint); median and p90 over the crash-free flights, fractions of all "
              "flights:", "",
              "| condition | median | p90 | < 0.25 m | < 0.5 m |", "|---|---|---|---|---|"]
    for label, s in metrics["conditions"].items():
        if "final_pos_err_p90_m" in s:
            lines.append(f"| {label} | {s['final_pos_err_median_m']:.3f} m | {s['final_pos_err_p90_m']:.3f} m | "
                         f"{100 * s['final_within_0.25m_fraction']:.1f} % | "
                         f"{100 * s['final_within_0.5m_fraction']:.1f} % |")
    if rec["task"] == "waypoint":
        lines += ["", "At each flight's closest approach to the waypoint:", "",
                  "| condition | within 0.1 m | yaw within 5 deg | course within 5 deg "
                  "| median yaw error | median course error | median climb angle |",
                  "|---|---|---|---|---|---|---|"]
        for label, s in metrics["conditions"].items():
            lines.append(f"| {label} | {100 * s['within_sphere_fraction']:.1f} % | "
                         f"{100 * s['yaw_ok_at_closest_fraction']:.1f} % | "
                         f"{100 * s['vel_dir_ok_at_closest_fraction']:.1f} % | "
                         f"{s['yaw_err_at_closest_median_deg']:.1f} deg | "
                         f"{s['vel_err_at_closest_median_deg']:.1f} deg | "
                         f"{s.get('climb_at_closest_median_deg', float('nan')):.1f} deg |")
    lines += ["", f"![evaluation]({name}_eval.png)", ""]
    lines += c_section(name, models_dir)
    if notes:
        lines += ["## Findings", "", notes.strip(), ""]
    lines += ["## Commands that made it", "", "```"]
    lines += commands or [rec.get("command", ""), metrics.get("command", "")]
    lines += ["```", ""]
    card = models_dir / f"{name}.md"
    card.write_text("\n".join(lines))
    return card


@training_command("gcnet-ship")
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="gcnet-ship", description=__doc__.split("\n")[0])
    ap.add_argument("--name", required=True, help="shipped model name, e.g. hover_nominal")
    ap.add_argument("--run", help="training folder (best.pt, <scenario>.onnx)")
    ap.add_argument("--eval", help="gcnet-eval output folder (metrics.json)")
    ap.add_argument("--c-only", action="store_true",
                    help="only write the shipped model's C files again and its card's C section")
    ap.add_argument("--sweep", nargs="*", default=[], help="training folders on data subsets")
    ap.add_argument("--commands", default=None, help="text file with the exact commands")
    ap.add_argument("--models-dir", default=None, help="default: gcnet_controller/models")
    ap.add_argument("--notes", default=None, help="markdown file with findings for the card")
    args = ap.parse_args(argv)
    models_dir = Path(args.models_dir) if args.models_dir else default_models_dir()
    if args.c_only:
        from gcnet_controller.c_export import UnsupportedModel

        try:
            card = rewrite_c_section(args.name, models_dir)
        except (FileNotFoundError, UnsupportedModel, ValueError) as exc:
            print(f"gcnet-ship: error: {exc}", file=sys.stderr)
            return 2
        print(f"wrote {models_dir / args.name}.h, .c and the C section of {card}")
        return 0
    if not (args.run and args.eval):
        ap.error("--run and --eval are required (or --c-only)")
    commands = Path(args.commands).read_text().strip().splitlines() if args.commands else []
    try:
        card = write_card(args.name, Path(args.run), Path(args.eval), models_dir,
                          [Path(s) for s in args.sweep], commands,
                          Path(args.notes).read_text() if args.notes else "")
    except (FileNotFoundError, KeyError, ValueError) as exc:   # ModelError, UnsupportedModel: ValueErrors
        print(f"gcnet-ship: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {card}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
