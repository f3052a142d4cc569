"""The shard streams through real DataLoader workers: splitting by rank and worker, seeding,
mixing, and skipping broken input (rig_lightning/data/streams.py, datamodule.py)."""

import logging
from collections import Counter

import numpy as np
import pytest
import torch

from rig_lightning.data import DataError, RigDataModule
from rig_lightning.io.shards import encode_sample

from .data_assets import (
    NUM_VAL,
    assert_same_batches,
    broken_sample,
    chain_asset,
    chain_skeleton,
    fake_trainer,
    make_asset,
    shard_of_keys,
    write_dataset,
    write_shard,
)

SMALL = dict(num_points=64, max_joints=8, batch_size=2, num_workers=2, shuffle_buffer=4)


def module_for_rank(
    rank: int, world_size: int, stage: str = "fit", epoch: int = 0, **kwargs
) -> RigDataModule:
    """A data module set up as rank `rank` of `world_size` would see it under a trainer."""
    module = RigDataModule(**{**SMALL, **kwargs})
    module.trainer = fake_trainer(rank, world_size, epoch)
    module.setup(stage)
    return module


def batches(module: RigDataModule, loader) -> list[dict]:
    """All batches of a loader, through the hook Lightning calls before moving a batch."""
    return [module.on_before_batch_transfer(batch, 0) for batch in loader]


def keys_of(batch_list) -> list[str]:
    return [key for batch in batch_list for key in batch["__key__"]]


def test_without_resampling_ranks_read_disjoint_shards(dataset):
    directory, _ = dataset
    owner = shard_of_keys(directory, "train")
    seen = {}
    for rank in (0, 1):
        module = module_for_rank(rank, 2, train=str(directory), resampled=False, batches_per_epoch=8)
        got = batches(module, module.train_dataloader())
        module.teardown("fit")
        assert len(got) == 8 and all(len(batch["__key__"]) == 2 for batch in got)
        seen[rank] = {owner[key] for key in keys_of(got)}
    # split_by_node: rank r reads shards r, r + 2, ... (all of them: each worker loops over its 2)
    assert seen[0] == {f"train-{i:06d}.tar" for i in (0, 2, 4, 6)}
    assert seen[1] == {f"train-{i:06d}.tar" for i in (1, 3, 5, 7)}


def test_fewer_batches_than_workers_and_uneven_quotas_still_sum_up(dataset):
    directory, _ = dataset
    for count in (1, 3):
        module = module_for_rank(0, 2, train=str(directory), batches_per_epoch=count)
        assert len(module.train_dataloader()) == count == len(batches(module, module.train_dataloader()))


def test_a_validation_epoch_sees_every_sample_once_across_ranks_and_workers(dataset):
    directory, keys = dataset
    seen = []
    for rank in (0, 1):
        module = module_for_rank(rank, 2, "validate", val=str(directory))
        rank_keys = keys_of(batches(module, module.val_dataloader()))
        assert rank_keys  # 4 val shards: one per rank and worker
        seen += rank_keys
    assert len(seen) == NUM_VAL and sorted(seen) == sorted(keys["val"])


def val_batches(directory, **kwargs) -> list[dict]:
    module = module_for_rank(0, 1, "validate", val=str(directory), **kwargs)
    return batches(module, module.val_dataloader())


def test_same_seed_gives_identical_validation_batches(dataset):
    directory, _ = dataset
    first, again = val_batches(directory, seed=5), val_batches(directory, seed=5)
    assert len(first) > 1
    assert_same_batches(first, again)
    other = val_batches(directory, seed=6)
    assert keys_of(other) == keys_of(first) and not torch.equal(other[0]["points"], first[0]["points"])


def test_an_evaluation_sample_does_not_depend_on_ranks_or_workers(dataset):
    directory, _ = dataset

    def points_by_key(world_size, num_workers):
        out = {}
        for rank in range(world_size):
            module = module_for_rank(
                rank, world_size, "validate", val=str(directory), num_workers=num_workers
            )
            for batch in batches(module, module.val_dataloader()):
                out.update(zip(batch["__key__"], batch["points"]))
        return out

    single, split = points_by_key(1, 0), points_by_key(2, 2)
    assert single.keys() == split.keys() and all(torch.equal(single[k], split[k]) for k in single)


def test_training_is_seeded_by_epoch(dataset):
    directory, _ = dataset

    def first_batch(epoch, seed=0):
        module = module_for_rank(0, 1, train=str(directory), batches_per_epoch=2, epoch=epoch, seed=seed)
        return batches(module, module.train_dataloader())[0]

    epoch0, again, epoch1 = first_batch(0), first_batch(0), first_batch(1)
    assert epoch0["__key__"] == again["__key__"] and torch.equal(epoch0["points"], again["points"])
    assert not torch.equal(epoch0["points"], epoch1["points"])
    assert not torch.equal(epoch0["points"], first_batch(0, seed=1)["points"])


def test_without_a_trainer_each_pass_is_a_new_epoch(dataset):
    directory, _ = dataset
    module = RigDataModule(train=str(directory), batches_per_epoch=1, **SMALL)
    loader = module.train_dataloader()
    first, second = next(iter(loader)), next(iter(loader))
    assert not torch.equal(first["points"], second["points"])


def test_datasets_are_mixed_by_their_weights(tmp_path):
    write_dataset(tmp_path / "a", prefix="a_", val=0, test=0)
    write_dataset(tmp_path / "b", prefix="b_", val=0, test=0)
    specs = [str(tmp_path / "a"), str(tmp_path / "b")]

    def share_of_a(weights):
        module = module_for_rank(
            0,
            1,
            train=specs,
            train_weights=weights,
            batch_size=25,
            batches_per_epoch=8,
            num_workers=0,
            num_points=16,
        )
        keys = keys_of(batches(module, module.train_dataloader()))
        return np.mean([key.startswith("a_") for key in keys])

    assert share_of_a([1.0, 0.0]) == 1.0
    assert share_of_a([3.0, 1.0]) == pytest.approx(0.75, abs=0.1)


@pytest.fixture
def broken_dataset(tmp_path):
    """Good val shard (3 samples) + a shard with a good, a corrupt and a 12-joint sample + junk."""
    write_dataset(tmp_path, train=0, val=3, test=0)
    good = encode_sample(chain_asset(7))
    good["__key__"] = "extra_good"
    big = encode_sample(make_asset("too_big", *chain_skeleton(12)))
    write_shard(tmp_path / "val-000001.tar", [good, broken_sample("broken_one"), big])
    (tmp_path / "val-000002.tar").write_bytes(b"\x00not a tar archive\x00" * 100)
    return tmp_path


def test_broken_input_is_skipped_and_counted_across_workers(broken_dataset):
    module = module_for_rank(0, 1, "validate", val=str(broken_dataset / "val-*.tar"), num_workers=2)
    keys = keys_of(batches(module, module.val_dataloader()))
    assert sorted(keys) == ["extra_good", "tube_000", "tube_001", "tube_002"]
    expected = {"val/bad_shards": 1, "val/corrupt_samples": 1, "val/too_many_joints": 1}
    assert dict(module.skipped) == expected
    assert module.report_skipped("val") == {"bad_shards": 1, "corrupt_samples": 1, "too_many_joints": 1}
    assert module.report_skipped("val") == {"bad_shards": 0, "corrupt_samples": 0, "too_many_joints": 0}


def test_skips_are_logged_with_shard_and_key(broken_dataset, caplog):
    module = module_for_rank(0, 1, "validate", val=str(broken_dataset / "val-*.tar"), num_workers=0)
    with caplog.at_level(logging.WARNING):
        batches(module, module.val_dataloader())
    text = caplog.text
    assert "unreadable shard" in text and "val-000002.tar" in text
    assert "sample broken_one of shard" in text and "val-000001.tar" in text and "too_big" in text


def test_training_on_broken_shards_keeps_going(broken_dataset):
    for name in ("val-000000.tar", "val-000001.tar", "val-000002.tar"):
        (broken_dataset / name).rename(broken_dataset / name.replace("val", "train"))
    spec = str(broken_dataset / "train-*.tar")
    for resampled, cache_mb in ((True, 0), (False, 0), (True, 64)):  # a cache keeps no broken sample
        module = module_for_rank(
            0, 1, train=spec, resampled=resampled, batches_per_epoch=6, num_workers=2, cache_mb=cache_mb
        )
        got = batches(module, module.train_dataloader())
        assert len(got) == 6
        counts = Counter({key.split("/")[1]: n for key, n in module.skipped.items()})
        assert counts["bad_shards"] > 0 and counts["corrupt_samples"] > 0 and counts["too_many_joints"] > 0


def test_nothing_readable_is_an_error_not_a_hang(tmp_path, caplog):
    (tmp_path / "train-000000.tar").write_bytes(b"junk")
    module = module_for_rank(
        0, 1, train=str(tmp_path / "train-000000.tar"), num_workers=0, batches_per_epoch=1
    )
    with caplog.at_level(logging.ERROR), pytest.raises(DataError, match="skips in a row"):
        next(iter(module.train_dataloader()))


def one_shard(path, count: int) -> list[str]:
    """A validation shard of `count` chain assets; their keys."""
    samples = [encode_sample(chain_asset(index)) for index in range(count)]
    write_shard(path, samples)
    return [sample["__key__"] for sample in samples]


@pytest.mark.parametrize("world_size, num_workers", [(2, 2), (8, 0), (3, 1)])
def test_fewer_shards_than_ranks_split_the_samples(tmp_path, world_size, num_workers):
    keys = one_shard(tmp_path / "val-000000.tar", 5)
    seen = {}
    for rank in range(world_size):
        module = module_for_rank(rank, world_size, "validate", val=str(tmp_path), num_workers=num_workers)
        seen[rank] = keys_of(batches(module, module.val_dataloader()))
    assert sorted(key for rank_keys in seen.values() for key in rank_keys) == sorted(keys)  # each once
    slots = world_size * max(num_workers, 1)
    # every rank (and worker) keeps every n-th sample: rank r's are slots r * workers + w
    for rank, rank_keys in seen.items():
        mine = {keys[i] for i in range(len(keys)) if i % slots // max(num_workers, 1) == rank}
        assert set(rank_keys) == mine


def test_a_shard_read_by_several_ranks_is_reported_once(tmp_path, caplog):
    one_shard(tmp_path / "val-000000.tar", 2)
    (tmp_path / "val-000001.tar").write_bytes(b"not a tar archive")
    counts = Counter()
    with caplog.at_level(logging.WARNING):
        for rank in range(3):  # 2 shards for 3 ranks: all read both
            module = module_for_rank(rank, 3, "validate", val=str(tmp_path / "val-*.tar"), num_workers=0)
            batches(module, module.val_dataloader())
            counts.update(module.skipped)
    assert counts == {"val/bad_shards": 1}
    assert caplog.text.count("unreadable shard") == 1


def test_an_empty_batch_has_the_layout_of_a_real_one(dataset):
    directory, _ = dataset
    module = module_for_rank(0, 1, "validate", val=str(directory))
    loader = module.val_dataloader()
    real, empty = batches(module, loader)[0], loader.dataset.empty_batch()
    assert empty.keys() == real.keys() and empty["__key__"] == []
    for name, tensor in real.items():
        if name != "__key__":
            assert empty[name].shape == (0, *tensor.shape[1:]) and empty[name].dtype == tensor.dtype, name


def test_a_bad_shard_of_a_mixed_stream_is_named_by_its_own_dataset(tmp_path, caplog):
    """Each mixed dataset reads its shards in turn; an error part-way through one names that
    shard, not the one another dataset opened meanwhile."""
    cut, whole = tmp_path / "cut", tmp_path / "whole"
    for folder in (cut, whole):
        folder.mkdir()
        write_shard(folder / "train-000000.tar", [encode_sample(chain_asset(index)) for index in range(6)])
    shard = cut / "train-000000.tar"
    shard.write_bytes(shard.read_bytes()[: shard.stat().st_size // 2 + 700])  # cut short inside a member
    module = module_for_rank(
        0, 1, train=[str(cut), str(whole)], train_weights=[0.5, 0.5], batches_per_epoch=4, num_workers=0
    )
    with caplog.at_level(logging.WARNING):
        batches(module, module.train_dataloader())
    named = [line for line in caplog.text.splitlines() if "unreadable shard" in line]
    assert named and all(str(shard) in line for line in named), named
