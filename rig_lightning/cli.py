"""`rig-lightning fit|validate|test|predict`: LightningCLI over `RigLightningModule` and `RigDataModule`.

YAML files in configs/ are read with OmegaConf (`${...}` interpolation within a file); a group
may name another file (`model: model/small.yaml`, relative to the file that names it). Values
that must agree are linked, not repeated: the data loader pads to the network's `max_joints` and
samples its `num_points`.

Added to plain LightningCLI:
- the shards a subcommand reads are checked once the config is complete (all files and overrides
  merged), so a missing dataset fails at once with the parser's usage message, before a model,
  a process group or a worker exists;
- checkpoints of a run go to `<trainer.default_root_dir>/checkpoints` rather than into the
  logger's new `version_N` folder, so that `--ckpt_path last` of a second (or requeued) run finds
  the first run's `last.ckpt`;
- a run folder belongs to one run: a fit that would start afresh where checkpoints already are is
  refused, and a resume whose budget or schedule (`training.schedule_of`) differs from its
  checkpoint's is refused unless `--change_budget=true` (docs/training.md, "Resuming");
- every trainer gets `preemption.RunSignals`: SIGINT, SIGTERM and SLURM's requeue signal stop or
  save the run at a point all ranks agree on;
- `predict` keeps no predictions in memory unless `--return_predictions=true`: the configs'
  `callbacks.RigWriter` writes them batch by batch.
"""

from __future__ import annotations

import os
import sys
import warnings
from pathlib import Path

import torch
from lightning.pytorch import Trainer
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.cli import LightningCLI
from lightning.pytorch.trainer.states import TrainerFn

from rig_lightning.data.datamodule import RigDataModule, splits_read
from rig_lightning.data.sources import resolve_datasets
from rig_lightning.preemption import RunSignals
from rig_lightning.training import RigLightningModule, check_loss_weights, schedule_of

# where each entry of `training.schedule_of` is set on the command line
SCHEDULE_FLAGS = {
    "max_steps": "trainer.max_steps",
    "max_epochs": "trainer.max_epochs",
    "max_time": "trainer.max_time",
    "warmup_steps": "model.warmup_steps",
    "min_lr_ratio": "model.min_lr_ratio",
}


def _flag(key: str, value) -> str:
    """`--section.key=value` as it is typed (max_time as DD:HH:MM:SS)."""
    if key == "max_time" and value is not None:
        minutes, seconds = divmod(int(value), 60)
        hours, minutes = divmod(minutes, 60)
        days, hours = divmod(hours, 24)
        value = f"{days:02d}:{hours:02d}:{minutes:02d}:{seconds:02d}"
    return f"--{SCHEDULE_FLAGS[key]}={'null' if value is None else value}"


class RigLightningCLI(LightningCLI):
    """LightningCLI with the linked sizes, the shard check and the run's checkpoint folder."""

    def add_arguments_to_parser(self, parser) -> None:
        parser.link_arguments("model.network.max_joints", "data.max_joints")
        parser.link_arguments("model.network.num_points", "data.num_points")
        parser.add_argument(
            "--change_budget",
            type=bool,
            default=False,
            help="fit --ckpt_path: go on with this command's max_steps, max_epochs, max_time, warmup_steps "
            "and min_lr_ratio where they differ from the checkpoint's (the learning rate then follows "
            "the new schedule from the resumed step); without it such a resume is refused",
        )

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
        if self.subcommand == "predict" and self._get(self.config, "return_predictions") is None:
            # callbacks.RigWriter writes each batch; kept in memory too they would grow with the test set
            self.config["predict"]["return_predictions"] = False

    def instantiate_trainer(self, **kwargs) -> Trainer:
        """The trainer, its checkpoints without a `dirpath` sent to `<default_root_dir>/checkpoints`,
        with `RunSignals` first among its callbacks (it acts before checkpoints are written)."""
        trainer = super().instantiate_trainer(**kwargs)
        folder = os.path.realpath(os.path.join(trainer.default_root_dir, "checkpoints"))
        for callback in trainer.checkpoint_callbacks:
            if isinstance(callback, ModelCheckpoint) and callback.dirpath is None:
                callback.dirpath = folder
        if not any(isinstance(callback, RunSignals) for callback in trainer.callbacks):
            trainer.callbacks.insert(0, RunSignals())
        return trainer

    def before_fit(self) -> None:
        """Refuse a fresh fit into a folder that holds another run's checkpoints, and a resume
        whose budget or schedule differs from its checkpoint's (unless `--change_budget=true`)."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Lightning warns itself when it resolves the path again
            try:  # None: the fit starts afresh
                path = self.trainer._checkpoint_connector._parse_ckpt_path(
                    TrainerFn.FITTING,
                    self._get(self.config, "ckpt_path"),
                    model_provided=True,
                    model_connected=False,
                )
            except ValueError:
                return  # e.g. --ckpt_path hpc without an hpc checkpoint: Lightning's own error follows
        if path is None:
            used = self._checkpoints_in_run_folder()
            if used:
                self.parser.error(
                    f"{', '.join(map(str, used[:3]))}{' ...' if len(used) > 3 else ''}: this run folder "
                    "already holds the checkpoints of a run, which a new fit would replace. Resume that run "
                    "with --ckpt_path last, or start a new one in another folder with "
                    "--trainer.default_root_dir=PATH"
                )
            return
        try:
            checkpoint = torch.load(path, map_location="cpu", mmap=True, weights_only=False)
        except Exception as error:  # noqa: BLE001 - any unreadable file gets the same message
            self.parser.error(f'Parser key "ckpt_path": {path} is not a readable checkpoint ({error})')
        saved = checkpoint.get("schedule")
        if saved is None or self._get(self.config, "change_budget"):
            return  # a checkpoint from before schedules were saved, or a change on purpose
        now = schedule_of(self.trainer, self.model)
        changed = [key for key in SCHEDULE_FLAGS if saved.get(key) != now[key]]
        if changed:
            self.parser.error(
                f'Parser key "ckpt_path": {path} was trained with '
                f"{' '.join(_flag(key, saved.get(key)) for key in changed)}; this command has "
                f"{' '.join(_flag(key, now[key]) for key in changed)}. To resume it as it was, add the "
                f"former; to go on with this command's values on purpose, add --change_budget=true (the "
                f"learning rate then follows their schedule from step {checkpoint.get('global_step', '?')} on)"
            )

    def _checkpoints_in_run_folder(self) -> list[Path]:
        """Checkpoint files where this fit would write its own: the ModelCheckpoint folders and the
        hpc checkpoints of `default_root_dir`."""
        folders = {Path(c.dirpath) for c in self.trainer.checkpoint_callbacks if getattr(c, "dirpath", None)}
        found = [path for folder in sorted(folders) for path in sorted(folder.glob("*.ckpt"))]
        return found + sorted(Path(self.trainer.default_root_dir).glob("hpc_ckpt_*.ckpt"))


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
