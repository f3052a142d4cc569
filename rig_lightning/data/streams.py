"""The WebDataset streams: batches for training (endless, mixed, shuffled) and for evaluation
(every sample once, in a fixed order).

Both are `IterableDataset`s that build their pipeline inside each DataLoader worker from
WebDataset stages (`split_by_node`, `split_by_worker`, `tarfile_samples`, `shuffle`; evaluation
splits by sample where shards are fewer than ranks or workers) and batch there, so a DataLoader over them uses `batch_size=None`. Rank and world size come from the
`RANK` / `WORLD_SIZE` environment (WebDataset's convention; `RigDataModule.setup` sets them from
the trainer, because spawned workers have no process group to ask).

Skipped input (unreadable shards, corrupt samples, assets with too many joints) is logged as a
warning naming the shard and key, and counted; each batch carries the counts of its worker
since its previous batch in `batch["__skipped__"]` (keys `"{split}/{reason}"`), which
`RigDataModule.on_before_batch_transfer` removes and adds up in the main process.
"""

from __future__ import annotations

import logging
import multiprocessing
import random
import signal
from collections import Counter
from collections.abc import Callable, Iterator

import numpy as np
import webdataset as wds
from torch.utils.data import IterableDataset
from webdataset.tariterators import tarfile_samples

from rig_lightning.data.cache import AssetCache
from rig_lightning.data.examples import (
    Example,
    ExampleConfig,
    TooManyJoints,
    collate,
    key_generator,
    make_example,
)

log = logging.getLogger(__name__)

REASONS = ("bad_shards", "corrupt_samples", "too_many_joints")


class DataError(RuntimeError):
    """The input yields nothing usable (every shard or sample in a long run was skipped)."""


class SkipLog:
    """Logs and counts what a stream skips, in the worker process that skips it.

    `max_consecutive` failures in a row without one good example raise DataError: a stream whose
    shards are all unreadable would otherwise spin forever and hang every rank.
    """

    def __init__(self, split: str, max_consecutive: int = 1000):
        self.split = split
        self.max_consecutive = max_consecutive
        self.pending: Counter = Counter()
        self.consecutive = 0

    def shards(self, urls: Iterator[str], report: bool = True) -> tuple[Iterator[dict], Callable]:
        """Shard dicts for `tarfile_samples` and its error handler, which names the shard being
        read: one pair per dataset, so a mixed stream names the right one. `report` False: the
        handler only skips (another worker reports that shard)."""
        current = ["?"]

        def tracked() -> Iterator[dict]:
            for url in urls:
                current[0] = url
                yield {"url": url}

        def handler(error: Exception) -> bool:
            if report:
                self._skip("bad_shards", f"unreadable shard {current[0]} ({type(error).__name__}: {error})")
            return True

        return tracked(), handler

    def _skip(self, reason: str, message: str) -> None:
        self.pending[f"{self.split}/{reason}"] += 1
        self.consecutive += 1
        log.warning("%s data: skipping %s", self.split, message)
        if self.consecutive >= self.max_consecutive:
            raise DataError(f"{self.split} data: {self.consecutive} skips in a row, last: {message}")

    def sample_error(self, sample: dict, reason: str, error: Exception) -> None:
        key, url = sample.get("__key__", "?"), sample.get("__url__", "?")
        self._skip(reason, f"sample {key} of shard {url} ({type(error).__name__}: {error})")

    def success(self) -> None:
        self.consecutive = 0

    def take(self) -> dict[str, int]:
        """The counts since the last call (then reset)."""
        counts, self.pending = dict(self.pending), Counter()
        return counts


class _Stream(IterableDataset):
    """What both streams share: shard URLs, example making, batching and skip counting. Decoded
    assets are kept in each worker's `AssetCache` up to `cache_bytes` (0: decoded every time)."""

    def __init__(
        self,
        split: str,
        datasets: list[list[str]],
        config: ExampleConfig,
        batch_size: int,
        seed: int,
        cache_bytes: int = 0,
    ):
        super().__init__()
        self.split = split
        self.datasets = datasets
        self.config = config
        self.batch_size = batch_size
        self.seed = seed
        self.skips = SkipLog(split)
        self.cache = AssetCache(split, cache_bytes)

    def _examples(self, samples: Iterator[dict], rng_of) -> Iterator[Example]:
        """Decode and convert raw samples, skipping (and counting) the broken ones."""
        for sample in samples:
            try:
                asset, surface = self.cache.get(sample)
                example = make_example(asset, self.config, rng_of(asset.key), surface)
            except TooManyJoints as error:
                self.skips.sample_error(sample, "too_many_joints", error)
                continue
            except Exception as error:  # noqa: BLE001 - any broken input is skipped, not fatal
                self.skips.sample_error(sample, "corrupt_samples", error)
                continue
            self.skips.success()
            yield example

    def _batch(self, examples: list[Example]) -> dict:
        batch = collate(examples, self.config.max_joints)
        batch["__skipped__"] = self.skips.take()
        return batch


class TrainStream(_Stream):
    """Endless shuffled training examples, cut into `batches_per_epoch` batches per rank.

    Each worker's stream is seeded from (seed, rank, worker, epoch); `set_epoch` is called by
    `EpochLoader` before each pass. The epoch lives in shared memory, so persistent workers (and
    the assets their caches hold) see each new one. With several datasets, each example
    comes from dataset i with probability `weights[i]`. `resampled=True` draws shards with
    replacement (all ranks read all shards); `resampled=False` gives every rank and worker a
    disjoint subset of each dataset's shards, read in a new order each pass.
    """

    def __init__(
        self,
        datasets: list[list[str]],
        config: ExampleConfig,
        batch_size: int,
        seed: int,
        *,
        batches_per_epoch: int,
        weights: list[float] | None = None,
        resampled: bool = True,
        shuffle_buffer: int = 256,
        cache_bytes: int = 0,
    ):
        super().__init__("train", datasets, config, batch_size, seed, cache_bytes)
        weights = [1.0] * len(datasets) if weights is None else list(weights)
        if len(weights) != len(datasets) or min(weights) < 0 or sum(weights) <= 0:
            raise ValueError(f"train_weights {weights} do not fit {len(datasets)} train datasets")
        self.weights = np.asarray(weights, np.float64) / sum(weights)
        self.batches_per_epoch = batches_per_epoch
        self.resampled = resampled
        self.shuffle_buffer = shuffle_buffer
        # Written by the main process, read by workers when a pass starts (so no lock).
        self._epoch = multiprocessing.Value("q", 0, lock=False)

    @property
    def epoch(self) -> int:
        return self._epoch.value

    def set_epoch(self, epoch: int) -> None:
        self._epoch.value = epoch

    def __len__(self) -> int:
        return self.batches_per_epoch

    def _shards(self, urls: list[str], rng: random.Random) -> Iterator[str]:
        """Endless shard URLs of one dataset for this rank and worker."""
        if self.resampled:
            while True:
                yield urls[rng.randrange(len(urls))]
        mine = [shard["url"] for shard in wds.split_by_worker(wds.split_by_node({"url": u} for u in urls))]
        while True:
            yield from rng.sample(mine, len(mine))

    def _active_workers(self) -> int:
        """How many of this rank's workers have data: all when resampling, else those that got
        at least one shard of every dataset (the others yield nothing)."""
        rank, world_size, _, num_workers = wds.utils.pytorch_worker_info()
        if self.resampled:
            return num_workers
        shards = min(len(urls[rank::world_size]) for urls in self.datasets)
        if shards == 0:
            raise DataError(
                f"rank {rank} of {world_size} gets no train shard: with resampled=False every "
                "train dataset needs at least one shard per rank (better: ranks x workers)"
            )
        return min(num_workers, shards)

    def __iter__(self) -> Iterator[dict]:
        rank, _, worker, _ = wds.utils.pytorch_worker_info()
        active = self._active_workers()
        if worker >= active:
            return
        # This worker's share of the rank's batches (they add up to batches_per_epoch).
        quota = self.batches_per_epoch // active + (worker < self.batches_per_epoch % active)
        seeds = np.random.SeedSequence([self.seed, rank, worker, self.epoch]).generate_state(
            len(self.datasets) + 1
        )
        rng = np.random.default_rng(seeds[-1])
        sources = []
        for urls, source_seed in zip(self.datasets, seeds):
            shard_rng = random.Random(int(source_seed))
            shards, handler = self.skips.shards(self._shards(urls, shard_rng))
            samples = tarfile_samples(shards, handler=handler)
            if self.shuffle_buffer > 1:
                samples = wds.shuffle(self.shuffle_buffer, self.shuffle_buffer, rng=shard_rng)(samples)
            sources.append(iter(samples))
        examples = self._examples(self._mix(sources, rng), lambda key: rng)
        for _ in range(quota):
            yield self._batch([next(examples) for _ in range(self.batch_size)])

    def _mix(self, sources: list[Iterator[dict]], rng: np.random.Generator) -> Iterator[dict]:
        """Raw samples drawn from the datasets with the mixing weights (one source: as is)."""
        if len(sources) == 1:
            yield from sources[0]
            return
        while True:
            yield next(sources[rng.choice(len(sources), p=self.weights)])


class EvalStream(_Stream):
    """Every sample of the shards exactly once across all ranks and workers, unaugmented.

    With at least as many shards as ranks, each rank reads its own shards (`split_by_node`'s
    share), and with at least as many of those as workers, each worker its own. Where shards are
    fewer, the ranks (or a rank's workers) all read the same shards and keep every n-th sample, so
    one shard and 8 ranks still give every rank an eighth of the samples; only the kept samples
    are decoded. Each example is drawn from a generator seeded by (seed, key), so it is the same
    whatever the number of ranks and workers, and the order is fixed too.
    """

    def _share(self) -> tuple[list[str], int, int]:
        """This worker's shards and its part of their samples: those at positions `index` mod
        `count` of the samples it reads."""
        rank, world_size, worker, num_workers = wds.utils.pytorch_worker_info()
        urls = [url for urls in self.datasets for url in urls]
        count, index = 1, 0
        if len(urls) >= world_size:
            urls = urls[rank::world_size]
        else:
            count, index = world_size, rank
        if count == 1 and len(urls) >= num_workers:
            urls = urls[worker::num_workers]
        else:
            count, index = count * num_workers, index * num_workers + worker
        return urls, count, index

    def __iter__(self) -> Iterator[dict]:
        urls, count, index = self._share()
        # a shard that several workers read is reported by the first of them only
        shards, handler = self.skips.shards(iter(urls), report=index == 0)
        samples = tarfile_samples(shards, handler=handler)
        mine = (sample for position, sample in enumerate(samples) if position % count == index)
        examples = self._examples(mine, lambda key: key_generator(self.seed, key))
        # A batch is sent only once the next one has started (or the stream has ended), so the
        # last batch also carries the skips counted after its last example.
        held, batch = None, []
        for example in examples:
            batch.append(example)
            if len(batch) == self.batch_size:
                if held:
                    yield self._batch(held)
                held, batch = batch, []
        for last in (held, batch):
            if last:
                yield self._batch(last)
        leftover = self.skips.take()
        if leftover:  # only when this worker had no example at all
            log.warning("%s data: a worker with no valid sample skipped %s", self.split, leftover)

    def empty_batch(self) -> dict:
        """A batch of no shape in `collate`'s layout: what a rank that has run out of batches
        yields while another rank still has one (`datamodule.EvalLoader`)."""
        points = self.config.num_points
        blank = Example(
            "",
            np.zeros((points, 3), np.float32),
            np.zeros((points, 3), np.float32),
            np.zeros((1, 3), np.float32),
            np.full(1, -1),
            np.zeros((points, 1), np.float32),
            np.zeros(1, np.float32),
            np.zeros(1, np.int64),
            1.0,
        )
        return {name: value[:0] for name, value in collate([blank], self.config.max_joints).items()}


def ignore_run_signals(worker_id: int) -> None:
    """DataLoader `worker_init_fn`: the signals that stop or save a run are the main process's.

    Ctrl-C reaches every process of the terminal's group and SLURM signals every process of its
    tasks; a worker ended by one (SIGUSR1 ends a process by default) fails its main process's next
    batch at a point no other rank shares. SIGTERM keeps its default: it is how the main process
    (and multiprocessing at exit) ends a worker.
    """
    for signum in (signal.SIGINT, signal.SIGUSR1, signal.SIGUSR2):
        signal.signal(signum, signal.SIG_IGN)
    signal.set_wakeup_fd(-1)  # a forked worker must not write into the parent's signal watchdog
