"""Callbacks that child processes of the tests load with `--trainer.callbacks+=probes.NAME`
(tests/ is on their PYTHONPATH): what each rank did, and a validation slow enough to signal in."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import lightning as L

from rig_lightning.preemption import SIGNALS


class RankProbe(L.Callback):
    """Writes what one rank did to `<default_root_dir>/rank<R>.json` at the end of fit or test:
    batches, shapes, and the metrics it logged."""

    def __init__(self) -> None:
        self.record: dict = {"batches": 0}

    def on_train_start(self, trainer, pl_module):
        self.record.update(world_size=trainer.world_size, start_step=trainer.global_step)

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        self.record["batches"] += 1

    def on_validation_epoch_start(self, trainer, pl_module):
        self.record["val_shapes"] = 0

    def on_validation_batch_end(self, trainer, pl_module, outputs, batch, batch_idx, dataloader_idx=0):
        self.record["val_shapes"] += len(batch["points"])

    def on_test_batch_end(self, trainer, pl_module, outputs, batch, batch_idx, dataloader_idx=0):
        self.record["test_shapes"] = self.record.get("test_shapes", 0) + len(batch["points"])

    def _logged(self, trainer, prefix: str) -> dict:
        return {
            key: float(value) for key, value in trainer.callback_metrics.items() if key.startswith(prefix)
        }

    def on_validation_end(self, trainer, pl_module):
        if not trainer.sanity_checking:
            self.record["logged"] = self._logged(trainer, "val/")

    def _write(self, trainer) -> None:
        path = Path(trainer.default_root_dir) / f"rank{trainer.global_rank}.json"
        path.write_text(json.dumps(self.record))

    def on_train_end(self, trainer, pl_module):
        self.record["end_step"] = trainer.global_step
        self.record["weights_sum"] = float(sum(p.double().sum() for p in pl_module.network.parameters()))
        self._write(trainer)

    def on_test_end(self, trainer, pl_module):
        self.record.update(world_size=trainer.world_size, logged=self._logged(trainer, "test/"))
        self._write(trainer)


class SlowValidation(L.Callback):
    """Holds every batch of the run folder's first validation after training began for `hold_s`
    seconds, or until this rank got a stop or requeue signal, and first writes
    `<default_root_dir>/validating<R>` with the rank's process id, so that a test can send a signal
    while every rank is inside validation. A requeued job (same run folder) is not held."""

    hold_s = 2.0

    def __init__(self) -> None:
        self.active = False

    def on_validation_start(self, trainer, pl_module):
        marker = Path(trainer.default_root_dir) / f"validating{trainer.global_rank}"
        self.active = not trainer.sanity_checking and not marker.exists()
        if self.active:
            marker.parent.mkdir(parents=True, exist_ok=True)  # before the run's first checkpoint
            marker.write_text(str(os.getpid()))

    def on_validation_batch_start(self, trainer, pl_module, batch, batch_idx, dataloader_idx=0):
        deadline = time.monotonic() + self.hold_s
        while self.active and time.monotonic() < deadline:
            if SIGNALS.noted_stop or SIGNALS.noted_save:
                return
            time.sleep(0.05)


class SignalledValidation(SlowValidation):
    """`SlowValidation` that holds each batch until this rank's signal (at most 10 minutes), so that
    the validation cannot end before the signal however loaded the machine is: for Slurm, which
    signals every task (a signal to one rank of `SlowValidation` reaches the others through the
    ranks' agreement, which waits for the held rank)."""

    hold_s = 600.0
