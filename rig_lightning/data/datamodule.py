"""`RigDataModule`: the shard streams of docs/data_pipeline.md as a LightningDataModule.

Its `__init__` arguments are the `data:` section of the LightningCLI configs.
"""

from __future__ import annotations

import dataclasses
import logging
import os
from collections import Counter
from collections.abc import Callable, Iterator

import lightning as L
import torch
from lightning.pytorch.strategies import Strategy
from torch.utils.data import DataLoader

from rig_lightning.data.examples import ExampleConfig, SiblingOrder
from rig_lightning.data.sources import resolve_datasets
from rig_lightning.data.streams import REASONS, EvalStream, TrainStream, ignore_run_signals
from rig_lightning.preemption import SIGNALS

log = logging.getLogger(__name__)

# `predict` rigs the test shards (no augmentation, every sample once, like `test`)
_SPLITS_OF_STAGE = {"fit": ("train", "val"), "validate": ("val",), "test": ("test",), "predict": ("test",)}
_REQUIRED_SPLIT = {"fit": "train", "validate": "val", "test": "test", "predict": "test"}
_RANK_ENV = ("RANK", "WORLD_SIZE")


def splits_read(stage: str | None, specs: dict[str, object]) -> list[str]:
    """The splits that `stage` reads given the data `specs` (split -> spec or None): the ones it
    may use that are set, and the one it cannot do without even when unset."""
    required = _REQUIRED_SPLIT.get(stage)
    return [
        split
        for split in _SPLITS_OF_STAGE.get(stage, ("train", "val", "test"))
        if specs.get(split) is not None or split == required
    ]


class EpochLoader(DataLoader):
    """A DataLoader over a `TrainStream` that tells the stream its epoch before each pass.

    The epoch comes from `epoch_fn` (the trainer's current epoch) or, without one, from the
    number of passes so far. Workers persist from pass to pass (with their asset caches); the
    stream's epoch is shared with them, so each pass's streams are seeded from the new one.
    """

    def __init__(self, dataset: TrainStream, epoch_fn: Callable[[], int | None] | None = None, **kwargs):
        kwargs.setdefault("persistent_workers", kwargs.get("num_workers", 0) > 0)
        super().__init__(dataset, batch_size=None, **kwargs)
        self.epoch_fn = epoch_fn
        self.passes = 0

    def __iter__(self):
        epoch = self.epoch_fn() if self.epoch_fn is not None else None
        self.dataset.set_epoch(self.passes if epoch is None else epoch)
        self.passes += 1
        return super().__iter__()


class EvalLoader(DataLoader):
    """A DataLoader over an `EvalStream` that gives every rank the same number of batches.

    Before each batch the ranks agree, in one all-reduce (`preemption.SIGNALS.agree`), whether any
    of them still has one; a rank that has run out yields empty batches (`EvalStream.empty_batch`)
    until none has. So every rank makes the same calls (DDP's forward, the metrics' syncs) and none
    waits forever for another. The same all-reduce shares the ranks' signal notes: when they agree
    to stop or save the run, the pass ends on every rank at the same batch. `strategy_fn` gives the
    trainer's strategy (None: one process, nothing to agree with).
    """

    def __init__(self, dataset: EvalStream, strategy_fn: Callable[[], Strategy | None], **kwargs):
        super().__init__(dataset, batch_size=None, **kwargs)
        self.strategy_fn = strategy_fn

    def __iter__(self) -> Iterator[dict]:
        strategy, batches = self.strategy_fn(), super().__iter__()
        batch: dict | None = {}
        while True:
            batch = None if batch is None else next(batches, None)  # once run out, out for good
            [more] = SIGNALS.agree(strategy, batch is not None)
            if not more or SIGNALS.pending:
                return
            yield self.dataset.empty_batch() if batch is None else batch


class RigDataModule(L.LightningDataModule):
    """Streaming batches of rigged shapes from WebDataset shards (layout: docs/contracts.md).

    Args:
        train: training data: a dataset directory (with index.json), a WebDataset URL (path, brace
            pattern, `::`-joined URLs, `pipe:` command) or a glob; a list is several datasets,
            mixed by `train_weights`.
        val: validation data, same forms (a list is read as one concatenated set); None: no
            validation.
        test: test data, same forms as `val`.
        train_weights: probability of drawing from each train dataset (normalised); None: equal.
        num_points: surface samples L per shape.
        max_joints: joints J the batch has room for; assets with more are skipped and counted.
        batch_size: shapes per batch, for every split.
        num_workers: DataLoader worker processes per rank.
        batches_per_epoch: training batches per rank per epoch (the same on every rank, so DDP
            never waits on a rank that ran out).
        shuffle_buffer: samples held by each worker's shuffle buffer per train dataset (<= 1:
            no shuffling beyond the shard order).
        pose_probability: chance that a training sample is randomly posed.
        max_angle: largest rotation per joint of the pose augmentation, in degrees.
        sibling_order: the training skeletons' BFS sibling order: "random" (the paper's),
            "index" (as stored) or "spatial" (along `examples.SPATIAL_AXIS`; then evaluation's too).
        seed: seeds all randomness: training from (seed, rank, worker, epoch), evaluation from
            (seed, asset key).
        resampled: draw training shards with replacement on every rank (True), or give every
            rank and worker a disjoint share of the shards (False; needs >= ranks x workers
            shards per dataset to keep all workers busy).
        cache_mb: memory each training worker (or the process, without workers) may fill with
            decoded assets, so each is decoded once per run (`data.cache`); 0: decode every
            sample each time it is read.
    """

    def __init__(
        self,
        train: str | list[str] | None = None,
        val: str | list[str] | None = None,
        test: str | list[str] | None = None,
        train_weights: list[float] | None = None,
        num_points: int = 512,
        max_joints: int = 64,
        batch_size: int = 16,
        num_workers: int = 2,
        batches_per_epoch: int = 1000,
        shuffle_buffer: int = 256,
        pose_probability: float = 0.5,
        max_angle: float = 45.0,
        sibling_order: SiblingOrder = "random",
        seed: int = 0,
        resampled: bool = True,
        cache_mb: int = 0,
    ):
        super().__init__()
        if batch_size < 1 or batches_per_epoch < 1 or num_workers < 0 or cache_mb < 0:
            raise ValueError("batch_size and batches_per_epoch must be >= 1, num_workers and cache_mb >= 0")
        self.save_hyperparameters()
        self.specs = {"train": train, "val": val, "test": test}
        self.train_weights = train_weights
        # Built here so that a bad value fails when the CLI builds the module.
        self.train_config = ExampleConfig(num_points, max_joints, sibling_order, pose_probability, max_angle)
        # evaluation is deterministic: a spatial order stays, a random one becomes index order
        self.eval_config = ExampleConfig(
            num_points, max_joints, "spatial" if sibling_order == "spatial" else "index"
        )
        self.batch_size = batch_size
        self.num_workers = num_workers
        self.batches_per_epoch = batches_per_epoch
        self.shuffle_buffer = shuffle_buffer
        self.seed = seed
        self.resampled = resampled
        self.cache_mb = cache_mb
        self.datasets: dict[str, list[list[str]]] = {}  # split -> shard URLs per dataset
        self.skipped: Counter = Counter()  # "{split}/{reason}" -> count, whole run
        self._unreported: Counter = Counter()
        self._saved_env: dict[str, str | None] | None = None

    # -- set-up -----------------------------------------------------------------------------

    def setup(self, stage: str | None = None) -> None:
        """Resolve (and check) the shard URLs the stage needs; publish the rank for WebDataset."""
        self._publish_rank()
        for split in splits_read(stage, self.specs):
            self._resolved(split)
        self._check_shard_counts()

    def _check_shard_counts(self) -> None:
        world_size = 1 if self.trainer is None else self.trainer.world_size
        train = self.datasets.get("train")
        if train and self.train_weights is not None and len(self.train_weights) != len(train):
            raise ValueError(
                f"train_weights has {len(self.train_weights)} entries for {len(train)} train datasets"
            )
        if train and not self.resampled and min(map(len, train)) < world_size:
            raise ValueError(
                f"resampled=False needs at least one shard per rank ({world_size}) in every "
                f"train dataset; the smallest has {min(map(len, train))}"
            )

    def _publish_rank(self) -> None:
        # WebDataset's split_by_node reads RANK / WORLD_SIZE; Lightning sets neither, and workers
        # started with spawn/forkserver have no process group, so every rank would read every
        # shard. Environment variables are inherited by workers however they start.
        if self.trainer is None:
            return
        if self._saved_env is None:
            self._saved_env = {name: os.environ.get(name) for name in _RANK_ENV}
        os.environ["RANK"] = str(self.trainer.global_rank)
        os.environ["WORLD_SIZE"] = str(self.trainer.world_size)

    def teardown(self, stage: str | None = None) -> None:
        """Restore RANK / WORLD_SIZE as they were before `setup`."""
        for name, value in (self._saved_env or {}).items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value
        self._saved_env = None

    # -- loaders ----------------------------------------------------------------------------

    def _current_epoch(self) -> int | None:
        return None if self.trainer is None else self.trainer.current_epoch

    def _strategy(self) -> Strategy | None:
        return self.trainer.strategy if isinstance(self.trainer, L.Trainer) else None

    def _loader_kwargs(self) -> dict:
        return {
            "num_workers": self.num_workers,
            "pin_memory": torch.cuda.is_available(),
            "worker_init_fn": ignore_run_signals,
        }

    def _resolved(self, split: str) -> list[list[str]]:
        if split not in self.datasets:
            if self.specs[split] is None:
                raise ValueError(f"RigDataModule: no {split} data given (set `{split}`)")
            self.datasets[split] = resolve_datasets(self.specs[split], split)
        return self.datasets[split]

    def train_dataloader(self) -> EpochLoader:
        stream = TrainStream(
            self._resolved("train"),
            self.train_config,
            self.batch_size,
            self.seed,
            batches_per_epoch=self.batches_per_epoch,
            weights=self.train_weights,
            resampled=self.resampled,
            shuffle_buffer=self.shuffle_buffer,
            cache_bytes=self.cache_mb * 2**20,
        )
        return EpochLoader(stream, epoch_fn=self._current_epoch, **self._loader_kwargs())

    def _eval_dataloader(self, split: str, agree: bool = True, keep_mesh: bool = False) -> DataLoader | list:
        if self.specs[split] is None:
            return []  # Lightning skips the loop
        config = dataclasses.replace(self.eval_config, keep_mesh=keep_mesh)
        stream = EvalStream(split, self._resolved(split), config, self.batch_size, self.seed)
        if agree:
            return EvalLoader(stream, self._strategy, **self._loader_kwargs())
        return DataLoader(stream, batch_size=None, **self._loader_kwargs())

    def val_dataloader(self) -> DataLoader | list:
        return self._eval_dataloader("val")

    def test_dataloader(self) -> DataLoader | list:
        return self._eval_dataloader("test")

    def predict_dataloader(self) -> DataLoader | list:
        # no collective per batch: uneven is fine; the meshes, for the rigged files of callbacks.RigWriter
        return self._eval_dataloader("test", agree=False, keep_mesh=True)

    # -- skip counts ------------------------------------------------------------------------

    def on_before_batch_transfer(self, batch: dict, dataloader_idx: int) -> dict:
        """Take the skip counts the workers put into the batch (see `streams`)."""
        counts = batch.pop("__skipped__", None) or {}
        self.skipped.update(counts)
        self._unreported.update(counts)
        return batch

    def report_skipped(self, split: str) -> dict[str, int]:
        """Counts per reason of `split` since the last report (every reason, zeros included);
        logs a warning when anything was skipped."""
        counts = {reason: self._unreported.pop(f"{split}/{reason}", 0) for reason in REASONS}
        if any(counts.values()):
            log.warning("%s data: skipped %s", split, ", ".join(f"{n} {r}" for r, n in counts.items() if n))
        return counts


def __getattr__(name: str):
    # the saved configs of earlier runs (results/*/config.yaml) name the callback by this path
    if name == "SkipReport":
        from rig_lightning.callbacks import SkipReport

        return SkipReport
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
