"""`rig-lightning fit|validate|test|predict`: LightningCLI over `RigLightningModule` and `RigDataModule`.

YAML files in configs/ are read with OmegaConf (`${...}` interpolation within a file); a group
may name another file (`model: model/small.yaml`, relative to the file that names it). Values
that must agree are linked, not repeated: the data loader pads to the network's `max_joints` and
samples its `num_points`.

Two things are added to plain LightningCLI:
- the shards a subcommand reads are checked once the config is complete (all files and overrides
  merged), so a missing dataset fails at once with the parser's usage message, before a model,
  a process group or a worker exists;
- checkpoints of a run go to `<trainer.default_root_dir>/checkpoints` rather than into the
  logger's new `version_N` folder, so that `--ckpt_path last` of a second (or requeued) run finds
  the first run's `last.ckpt`.
"""
from __future__ import annotations

import os
import sys

from lightning.pytorch import Trainer
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.cli import LightningCLI

from rig_lightning.data.datamodule import RigDataModule, splits_read
from rig_lightning.data.sources import resolve_datasets
from rig_lightning.training import RigLightningModule, check_loss_weights


class RigLightningCLI(LightningCLI):
    """LightningCLI with the linked sizes, the shard check and the run's checkpoint folder."""

    def add_arguments_to_parser(self, parser) -> None:
        parser.link_arguments("model.network.max_joints", "data.max_joints")
        parser.link_arguments("model.network.num_points", "data.num_points")

    def before_instantiate_classes(self) -> None:
        """Check that the data the subcommand reads exists (URLs and `pipe:` commands pass) and
        that the loss weights name known terms."""
        data = self._get(self.config, "data")
        specs = {split: data.get(split) for split in ("train", "val", "test")}
        for split in splits_read(self.subcommand or "fit", specs):
            if specs[split] is None:
                self.parser.error(f'Parser key "data.{split}": no {split} data given')
            try:
                resolve_datasets(specs[split], split)
            except (FileNotFoundError, ValueError) as error:
                self.parser.error(f'Parser key "data.{split}": {error}')
        try:
            check_loss_weights(self._get(self.config, "model").get("loss_weights") or {})
        except ValueError as error:
            self.parser.error(f'Parser key "model.loss_weights": {error}')

    def instantiate_trainer(self, **kwargs) -> Trainer:
        """The trainer, its checkpoints without a `dirpath` sent to `<default_root_dir>/checkpoints`."""
        trainer = super().instantiate_trainer(**kwargs)
        folder = os.path.realpath(os.path.join(trainer.default_root_dir, "checkpoints"))
        for callback in trainer.checkpoint_callbacks:
            if isinstance(callback, ModelCheckpoint) and callback.dirpath is None:
                callback.dirpath = folder
        return trainer


def cli_main(args: list[str] | None = None, run: bool = True) -> RigLightningCLI:
    """Run LightningCLI with our classes; `args` defaults to the command line.

    With `run=False` there is no subcommand: `args` are fit's options, and the caller gets the
    built model, data module and trainer to run itself.
    """
    if args is not None and list(args) == sys.argv[1:]:
        args = None  # the command line itself: LightningCLI reads it (and warns when given both)
    return RigLightningCLI(
        RigLightningModule,
        RigDataModule,
        parser_kwargs={"parser_mode": "omegaconf"},
        # a resumed or requeued run writes its config.yaml into the same folder again
        save_config_kwargs={"overwrite": True},
        seed_everything_default=0,
        run=run,
        args=args,
    )
