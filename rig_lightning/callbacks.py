"""The callbacks of the runs: the validation summary line, the skipped-data counts, and the writer
of `rig-lightning predict`."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import lightning as L
from lightning.pytorch.callbacks import BasePredictionWriter
from lightning.pytorch.utilities import rank_zero_only

from rig_lightning.data.datamodule import RigDataModule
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
    ("val/skin_points_avg_l1", "skin L1 (points)"),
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
        print(
            f"[validation] epoch {trainer.current_epoch} step {trainer.global_step}: " + ", ".join(shown),
            flush=True,
        )


class SkipReport(L.Callback):
    """Logs `data/{split}_{reason}` (summed over ranks) at the end of every epoch.

    Every rank logs every reason, so the cross-rank sums line up even where nothing was skipped.
    """

    def _report(self, trainer: L.Trainer, pl_module: L.LightningModule, split: str) -> None:
        datamodule = trainer.datamodule
        if not isinstance(datamodule, RigDataModule):
            return
        for reason, count in datamodule.report_skipped(split).items():
            pl_module.log(f"data/{split}_{reason}", float(count), reduce_fx="sum", sync_dist=True)

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._report(trainer, pl_module, "train")

    def on_validation_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._report(trainer, pl_module, "val")

    def on_test_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._report(trainer, pl_module, "test")


class RigWriter(BasePredictionWriter):
    """Writes what `rig-lightning predict` rigs: per test asset, `<key>.glb` (its mesh with the
    generated skeleton and skin weights), `<key>_rig.txt` (RigNet's format) and `<key>.png` (a
    preview), the writers of `rig-lightning rig`; and `predictions.json`, per asset its joint count
    and outputs or its error (`predictions_rank<r>.json` per rank under DDP). A failing asset is
    recorded and the others are written. `<key>` is the asset's key with '/' as '_', and `-2`,
    `-3`, ... added where an earlier key gave the same name.

    Args:
        output_dir: the folder written; default: `<trainer.default_root_dir>/predictions`.
    """

    def __init__(self, output_dir: str | None = None) -> None:
        super().__init__(write_interval="batch")
        self.output_dir = output_dir
        self.entries: list[dict] = []
        self.names: set[str] = set()  # the file names written so far: two keys never share one

    def folder(self, trainer: L.Trainer) -> Path:
        return Path(self.output_dir or Path(trainer.default_root_dir) / "predictions")

    def on_predict_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self.entries, self.names = [], set()
        self.folder(trainer).mkdir(parents=True, exist_ok=True)

    def write_on_batch_end(
        self,
        trainer: L.Trainer,
        pl_module: L.LightningModule,
        prediction: list[dict],
        batch_indices,
        batch: dict,
        batch_idx: int,
        dataloader_idx: int,
    ) -> None:
        from rig_lightning.inference import write_outputs
        from rig_lightning.rig import Rig
        from rig_lightning.rig_command import describe_error

        out = self.folder(trainer)
        for item in prediction:
            name = self.file_name(item["key"])
            entry = {"key": item["key"], "joints": len(item["parents"])}
            try:
                rig = Rig(item["joints"], item["parents"], weights=item["weights"])
                entry["outputs"] = write_outputs(
                    out, name, item["vertices"], item["faces"], rig, item["vertex_normals"]
                )
            except Exception as error:  # noqa: BLE001 - a failing asset is recorded, the others written
                entry["error"] = describe_error(Path(item["key"]), error)
                print(f"rig-lightning predict: {entry['error']}", file=sys.stderr)
            self.entries.append(entry)

    def file_name(self, key: str) -> str:
        """The key as a file name ('/' -> '_'), with `-2`, `-3`, ... where an earlier key had it."""
        name, n = key.replace("/", "_"), 1
        candidate = name
        while candidate in self.names:
            n += 1
            candidate = f"{name}-{n}"
        self.names.add(candidate)
        return candidate

    def on_predict_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        written = sum("error" not in entry for entry in self.entries)
        summary = {"written": written, "failed": len(self.entries) - written, "assets": self.entries}
        name = (
            "predictions.json" if trainer.world_size == 1 else f"predictions_rank{trainer.global_rank}.json"
        )
        (self.folder(trainer) / name).write_text(json.dumps(summary, indent=2) + "\n")
