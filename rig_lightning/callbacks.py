"""Callbacks of the training runs."""
from __future__ import annotations

import lightning as L
from lightning.pytorch.utilities import rank_zero_only

from rig_lightning.preemption import SIGNALS

SHOWN = (  # (logged key, printed label) of the validation summary line
    ("val/loss", "loss"),
    ("val/cd_j2j", "CD-J2J"),
    ("val/random_cd_j2j", "random joints CD-J2J"),
    ("val/iou", "IoU"),
    ("val/precision", "precision"),
    ("val/recall", "recall"),
    ("val/joint_count_error", "joint-count error"),
    ("val/cd_b2b", "CD-B2B"),
    ("val/connectivity_accuracy", "connectivity acc."),
    ("val/skin_avg_l1", "skin L1"),
)


class PrintValidationMetrics(L.Callback):
    """Prints one line of validation metrics per validation run (rank 0), so that a user watching
    the terminal sees whether it learned: CD-J2J beside the CD-J2J of random joints."""

    @rank_zero_only
    def on_validation_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if trainer.sanity_checking or SIGNALS.pending:  # a pass cut short by a signal logs nothing
            return
        metrics = trainer.callback_metrics
        shown = [f"{label} {float(metrics[key]):.4f}" for key, label in SHOWN if key in metrics]
        print(f"[validation] epoch {trainer.current_epoch} step {trainer.global_step}: " + ", ".join(shown),
              flush=True)
