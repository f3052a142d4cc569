"""The training worker's asset cache, and persistent workers across epochs
(rig_lightning/data/cache.py, streams.py, datamodule.py)."""

import logging

import numpy as np
import pytest
import torch
from webdataset.tariterators import tarfile_samples

from rig_lightning.data import EpochLoader, ExampleConfig, RigDataModule, TrainStream, resolve_urls
from rig_lightning.data.cache import AssetCache, asset_bytes
from rig_lightning.io.shards import SampleError, decode_sample, encode_sample

from .data_assets import NUM_TRAIN, assert_same_batches, broken_sample, chain_asset, fake_trainer
from .test_streams import SMALL, batches


def stream_passes(urls, cache_bytes: int, epochs=(0, 1, 2)) -> tuple[TrainStream, list[dict]]:
    """Every batch of one in-process TrainStream over `epochs`, posing every sample."""
    config = ExampleConfig(num_points=32, max_joints=8, sibling_order="random", pose_probability=1.0)
    stream = TrainStream(
        [urls], config, batch_size=4, seed=3, batches_per_epoch=10, shuffle_buffer=6, cache_bytes=cache_bytes
    )
    out = []
    for epoch in epochs:
        stream.set_epoch(epoch)
        out += list(stream)
    return stream, out


def test_a_cached_stream_gives_the_batches_of_an_uncached_one(dataset):
    directory, _ = dataset
    urls = resolve_urls(str(directory), "train")
    uncached, plain = stream_passes(urls, cache_bytes=0)
    cached, kept = stream_passes(urls, cache_bytes=2**30)
    # 3 epochs of 40 samples from 24 assets: every asset decoded once, every later read a hit
    assert_same_batches(plain, kept)
    assert cached.cache.misses == len(cached.cache.entries) <= NUM_TRAIN
    assert cached.cache.hits == 120 - cached.cache.misses > 0
    assert uncached.cache.entries == {} and uncached.cache.misses == 120
    # a kept asset is not changed by the examples made from it (posing, reordering)
    (url, key), (asset, _) = next(iter(cached.cache.entries.items()))
    fresh = decode_sample(next(s for s in tarfile_samples([{"url": url}]) if s["__key__"] == key))
    assert np.array_equal(asset.vertices, fresh.vertices) and np.array_equal(
        asset.rig.joints, fresh.rig.joints
    )
    assert np.array_equal(asset.rig.weights, fresh.rig.weights)


def sample_of(index: int) -> dict:
    sample = encode_sample(chain_asset(index))
    sample["__url__"] = "shard.tar"
    return sample


def test_asset_bytes_counts_the_mesh_the_skin_and_the_face_tables():
    asset, surface = AssetCache("train", 0).get(sample_of(3))
    vertices, faces, joints = len(asset.vertices), len(asset.faces), asset.rig.num_joints
    # float32 vertices, int32 faces (shared with the surface), float32 skin and joints;
    # float64 cumulative areas and float32 face normals
    expected = (
        vertices * 3 * 4 + faces * 3 * 4 + vertices * joints * 4 + joints * 3 * 4 + faces * 8 + faces * 3 * 4
    )
    assert asset_bytes(asset, surface) == expected


def test_a_full_cache_keeps_what_it_holds_and_decodes_the_rest(caplog):
    first = AssetCache("train", 0).get(sample_of(0))
    cache = AssetCache("train", int(2.5 * asset_bytes(*first)))  # room for two tubes of this size
    with caplog.at_level(logging.INFO):
        got = [cache.get(sample_of(index)) for index in (0, 5, 10, 0, 10)]
    assert [key for _, key in cache.entries] == ["tube_000", "tube_005"]
    assert cache.bytes == 2 * asset_bytes(*first) <= cache.max_bytes
    assert (cache.hits, cache.misses) == (1, 4)  # tube_000 again: a hit; tube_010: decoded twice
    assert got[1][0].key == "tube_005" and got[4][0].key == "tube_010"
    assert np.array_equal(got[4][0].vertices, decode_sample(sample_of(10)).vertices)
    assert caplog.text.count("asset cache is full at 2 assets") == 1


def test_a_broken_sample_is_not_kept_so_each_read_reports_it():
    cache = AssetCache("train", 2**30)
    for _ in range(2):
        with pytest.raises(SampleError, match="broken_one"):
            cache.get(broken_sample("broken_one"))
    assert cache.entries == {} and cache.misses == 2
    with pytest.raises(ValueError, match=">= 0"):
        AssetCache("train", -1)


def test_persistent_workers_seed_each_epoch_like_fresh_ones(dataset):
    """Workers (and their caches) live across epochs; each epoch's batches are those of
    workers started afresh for it, so the shared epoch reaches them."""
    directory, _ = dataset
    options = dict(SMALL, train=str(directory), batches_per_epoch=3, cache_mb=64)
    module = RigDataModule(**options)
    module.trainer = fake_trainer()
    module.setup("fit")
    loader = module.train_dataloader()
    assert loader.persistent_workers and loader.num_workers == 2
    persistent = []
    for epoch in range(3):
        module.trainer.current_epoch = epoch
        persistent.append(batches(module, loader))
    for epoch in range(3):
        fresh = RigDataModule(**{**options, "cache_mb": 0})
        fresh.trainer = fake_trainer(epoch=epoch)
        fresh.setup("fit")
        assert_same_batches(persistent[epoch], batches(fresh, fresh.train_dataloader()))
    assert not torch.equal(persistent[0][0]["points"], persistent[1][0]["points"])


def test_spawned_persistent_workers_see_the_new_epoch(dataset):
    """Under spawn (macOS's default) the stream, with its shared epoch, is pickled into workers."""
    directory, _ = dataset
    urls = resolve_urls(str(directory), "train")
    config = ExampleConfig(num_points=16, max_joints=8, sibling_order="random", pose_probability=1.0)

    def stream():
        return TrainStream(
            [urls], config, batch_size=2, seed=4, batches_per_epoch=2, shuffle_buffer=4, cache_bytes=2**20
        )

    loader = EpochLoader(stream(), num_workers=1, multiprocessing_context="spawn")
    spawned = [list(loader) for _ in range(2)]  # epochs 0 and 1 (no trainer: one per pass)
    in_process = stream()
    for epoch, got in enumerate(spawned):
        in_process.set_epoch(epoch)
        assert_same_batches(got, list(in_process))
