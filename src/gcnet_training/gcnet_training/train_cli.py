"""gcnet-train: train (or resume) a G&CNet on a dataset folder, then export it to ONNX.

  nice -n 19 gcnet-train --data data/hover_nominal --out runs/hover_nominal --max-minutes 20
  nice -n 19 gcnet-train --data data/hover_nominal data/hover_nominal_near --out runs/hover_nominal

Re-running the same command after an interruption resumes from runs/<name>/checkpoint.pt.
At the end the best weights are exported to <out>/<scenario>.onnx (normalization and metadata
inside) and the loss curve is in <out>/loss_curve.png.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from .core_install import training_command
from .train_config import TrainConfig


def build_parser() -> argparse.ArgumentParser:
    d = TrainConfig()
    ap = argparse.ArgumentParser(prog="gcnet-train", description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True, nargs="+",
                    help="dataset folder(s) with manifest.json and shards/; the first is the primary "
                         "(full box), further ones of the same scenario are added (e.g. its near region)")
    ap.add_argument("--repeat", type=int, nargs="+", default=None,
                    help="one integer per --data folder: its training samples enter every epoch this "
                         "many times (default 1 each; e.g. to weigh a small set of on-policy failures)")
    ap.add_argument("--out", required=True, help="output folder (checkpoints, curve, ONNX)")
    ap.add_argument("--epochs", type=int, default=d.epochs)
    ap.add_argument("--max-minutes", type=float, default=None,
                    help="wall-clock budget of the training, resumes included")
    ap.add_argument("--batch-size", type=int, default=d.batch_size)
    ap.add_argument("--lr", type=float, default=d.lr)
    ap.add_argument("--lr-patience", type=int, default=d.lr_patience)
    ap.add_argument("--early-stop", type=int, default=d.early_stop_patience,
                    help="stop after this many epochs without a better test MSE")
    ap.add_argument("--seed", type=int, default=d.seed)
    ap.add_argument("--threads", type=int, default=d.threads, help="torch threads (<= 2 here)")
    ap.add_argument("--train-trajectories", type=int, default=None,
                    help="use only this many training trajectories of the first dataset "
                         "(MSE against dataset size)")
    ap.add_argument("--init-from", default=None,
                    help="training folder or best.pt to start from (its weights and normalization)")
    ap.add_argument("--fresh", action="store_true", help="discard an existing checkpoint")
    ap.add_argument("--no-export", action="store_true", help="skip the ONNX export")
    return ap


@training_command("gcnet-train")
def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from .train import load_training_data, train   # torch: after the arguments are read
    config = TrainConfig(epochs=args.epochs, max_minutes=args.max_minutes,
                         batch_size=args.batch_size, lr=args.lr, lr_patience=args.lr_patience,
                         early_stop_patience=args.early_stop, seed=args.seed,
                         threads=args.threads, max_train_trajectories=args.train_trajectories,
                         init_from=args.init_from)
    try:
        config.validate()
        data = load_training_data(args.data, args.train_trajectories, args.seed, args.repeat)
        result = train(data, args.out, config, fresh=args.fresh,
                       log=lambda s: print(s, flush=True))
    except (ValueError, FileNotFoundError, RuntimeError) as exc:
        print(f"gcnet-train: error: {exc}", file=sys.stderr)
        return 2
    if not args.no_export:
        from .export import export_onnx

        onnx_path = Path(args.out) / f"{data.scenario.name}.onnx"
        meta = export_onnx(args.out, onnx_path)
        print(f"exported {onnx_path} (parity {meta['parity_max_abs_error']})", flush=True)
    print(f"best test MSE {result.best_test_mse:.3e}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
