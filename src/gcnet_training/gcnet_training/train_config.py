"""What a training run is configured with, and the names of what it writes: no torch here, so
that the command-line tools answer ``--help`` without importing it (~3 s)."""
from __future__ import annotations

from dataclasses import dataclass

CHECKPOINT = "checkpoint.pt"
BEST = "best.pt"
HISTORY = "history.json"
RESULT = "result.json"
LOSS_CURVE = "loss_curve.png"
CHECKPOINT_VERSION = 1


@dataclass
class TrainConfig:
    """Hyper-parameters; the defaults are the paper's where it gives them."""

    epochs: int = 1000
    max_minutes: float | None = None      # wall-clock budget of the whole training, resumes included
    batch_size: int = 256
    lr: float = 1e-3
    lr_factor: float = 0.5                # ReduceLROnPlateau on the test MSE
    lr_patience: int = 6
    min_lr: float = 1e-6
    early_stop_patience: int = 25         # epochs without a better test MSE
    seed: int = 0
    threads: int = 1
    max_train_trajectories: int | None = None   # subsample the training split (MSE vs size curve)
    eval_batch: int = 65536
    # start from a trained model (its best.pt, weights and input normalization) instead of
    # random weights: a network refined on an enlarged dataset (e.g. with on-policy states)
    init_from: str | None = None

    def validate(self) -> None:
        if self.epochs < 1:
            raise ValueError(f"epochs must be >= 1, got {self.epochs}")
        if self.batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {self.batch_size}")
        if not self.lr > 0:
            raise ValueError(f"lr must be positive, got {self.lr}")
        if self.max_minutes is not None and not self.max_minutes > 0:
            raise ValueError(f"max_minutes must be positive, got {self.max_minutes}")
        if self.threads < 1:
            raise ValueError(f"threads must be >= 1, got {self.threads}")
