"""Does one DataLoader worker keep up with training? Samples/s of the training stream in one
process (= one worker), without and with its asset cache, against samples/s that a training
step of the `small` model consumes.

    python benchmarks/data_pipeline.py [--data DIR] [--assets 48] [--batches 8] [--steps 3] [--rounds 3]

Without --data it synthesises a small dataset with `data_tools.synth.run_synth` into a temporary
folder. Prints per-stage costs (what the cache saves: decode and surface), the rates and the
ratio of the uncached stream to training (target: >= 10); the figures for this machine are in
docs/data_pipeline.md.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from webdataset.tariterators import tarfile_samples

from rig_lightning.data import ExampleConfig, TrainStream, collate, make_example, resolve_urls
from rig_lightning.data.cache import asset_bytes
from rig_lightning.data.sampling import Surface
from rig_lightning.io.shards import decode_sample
from rig_lightning.model import RigAnything
from rig_lightning.training import adamw, network_inputs


def dataset_dir(args, scratch: Path) -> Path:
    if args.data:
        return Path(args.data)
    from data_tools.synth import run_synth

    start = time.perf_counter()
    run_synth(scratch, args.assets, seed=0, shard_size=8, workers=2)
    print(f"synthesised {args.assets} assets in {time.perf_counter() - start:.1f} s")
    return scratch


def stage_costs(urls: list[str], config: ExampleConfig, repeats: int = 3) -> None:
    """Milliseconds per sample of decode, surface tables, example making from a kept surface
    (with and without posing), collation; and the memory a cache of these assets takes."""
    raw = list(tarfile_samples({"url": url} for url in urls))
    rng = np.random.default_rng(0)
    start = time.perf_counter()
    assets = [decode_sample(sample) for sample in raw for _ in range(repeats)]
    costs = {"decode": (time.perf_counter() - start) / len(assets) * 1e3}
    start = time.perf_counter()
    surfaces = [Surface.of(asset.vertices, asset.faces) for asset in assets]
    costs["surface"] = (time.perf_counter() - start) / len(assets) * 1e3
    for name, probability in (("example, rest pose", 0.0), ("example, posed", 1.0)):
        posed = ExampleConfig(config.num_points, config.max_joints, "random", probability, config.max_angle)
        start = time.perf_counter()
        examples = [make_example(asset, posed, rng, surface) for asset, surface in zip(assets, surfaces)]
        costs[name] = (time.perf_counter() - start) / len(assets) * 1e3
    start = time.perf_counter()
    collate(examples, config.max_joints)
    costs["collate"] = (time.perf_counter() - start) / len(examples) * 1e3
    sizes = [(len(a.vertices), a.rig.num_joints) for a in assets]
    print(
        f"{len(raw)} assets, vertices {min(s[0] for s in sizes)}-{max(s[0] for s in sizes)}, "
        f"joints {min(s[1] for s in sizes)}-{max(s[1] for s in sizes)}"
    )
    print("per sample: " + ", ".join(f"{name} {ms:.2f} ms" for name, ms in costs.items()))
    kept = np.mean([asset_bytes(asset, surface) for asset, surface in zip(assets, surfaces)])
    print(
        f"a cached asset: {kept / 2**20:.2f} MB on average, {kept * len(raw) / 2**20:.0f} MB for all {len(raw)} "
        f"(decode + surface saved per hit: {costs['decode'] + costs['surface']:.2f} ms)"
    )


def stream_rates(urls: list[str], config: ExampleConfig, batch_size: int, batches: int, cached: bool = False):
    """Samples/s of the full training stream (shards, shuffle, decode, sample, pose, collate) in
    this process, i.e. what one DataLoader worker delivers; one value per call of the generator
    it returns. The first batch (filling the shuffle buffer) is not timed; with `cached`, the
    stream first reads until its cache holds every asset (the state of a long run)."""
    stream = TrainStream(
        [urls],
        config,
        batch_size,
        seed=0,
        batches_per_epoch=10**9,
        shuffle_buffer=64,
        cache_bytes=2**40 if cached else 0,
    )
    iterator = iter(stream)
    next(iterator)
    assets = sum(1 for url in urls for _ in tarfile_samples([{"url": url}])) if cached else 0
    while len(stream.cache.entries) < assets:
        next(iterator)
    while True:
        start = time.perf_counter()
        count = sum(len(next(iterator)["__key__"]) for _ in range(batches))
        yield count / (time.perf_counter() - start)


def training_rates(batch: dict, steps: int):
    """Samples/s through forward + backward + AdamW step of the `small` model, one value per call
    of the generator it returns (after one untimed warm-up step)."""
    torch.manual_seed(0)
    model = RigAnything.from_preset("small")
    optimizer = adamw(model, lr=1e-4, weight_decay=0.05, betas=(0.9, 0.95))  # training's optimizer
    inputs = network_inputs(batch)

    def step():
        optimizer.zero_grad(set_to_none=True)
        model(**inputs)["loss"].backward()
        optimizer.step()

    step()
    while True:
        start = time.perf_counter()
        for _ in range(steps):
            step()
        yield steps * len(batch["points"]) / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", help="a dataset directory (default: synthesise one)")
    parser.add_argument("--assets", type=int, default=48, help="assets to synthesise")
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--batches", type=int, default=8, help="timed stream batches per round")
    parser.add_argument("--steps", type=int, default=3, help="timed training steps per round")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved timing rounds")
    args = parser.parse_args()
    preset = RigAnything.from_preset("small").config
    augmented = ExampleConfig(preset.num_points, preset.max_joints, "random", 1.0, 45.0)
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"torch {torch.__version__}, {torch.get_num_threads()} threads"
    )
    with tempfile.TemporaryDirectory() as scratch:
        urls = resolve_urls(str(dataset_dir(args, Path(scratch))), "train")
        stage_costs(urls, augmented)
        rest = ExampleConfig(preset.num_points, preset.max_joints, "random", 0.0, 45.0)
        batch = next(iter(TrainStream([urls], augmented, args.batch_size, seed=1, batches_per_epoch=1)))
        meters = {
            "posed": stream_rates(urls, augmented, args.batch_size, args.batches),
            "posed, cached": stream_rates(urls, augmented, args.batch_size, args.batches, cached=True),
            "rest": stream_rates(urls, rest, args.batch_size, args.batches),
            "train": training_rates(batch, args.steps),
        }
        # Interleaved rounds, medians: other load on the machine then hits all three alike.
        rates = {name: [] for name in meters}
        for _ in range(args.rounds):
            for name, meter in meters.items():
                rates[name].append(next(meter))
    posed, cached, rest_rate, consumed = (
        float(np.median(rates[name])) for name in ("posed", "posed, cached", "rest", "train")
    )
    print(
        f"pipeline, one worker, L={preset.num_points}, J={preset.max_joints}: {posed:.0f} samples/s with "
        f"pose augmentation on every sample ({rest_rate:.0f} samples/s without); with every asset "
        f"in its cache {cached:.0f} samples/s ({cached / posed:.1f}x)"
    )
    print(f"training step of the small model, batch {args.batch_size}: {consumed:.1f} samples/s")
    print(
        f"ratio (one worker / training): {posed / consumed:.1f}x (target >= 10x); with the cache "
        f"{cached / consumed:.1f}x"
    )


if __name__ == "__main__":
    main()
