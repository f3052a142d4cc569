"""Data specs -> shard URLs (rig_lightning/data/sources.py)."""

import json

import pytest

from rig_lightning.data import DataError, RigDataModule
from rig_lightning.data.sources import resolve_datasets, resolve_urls

from .data_assets import fake_trainer


def test_directory_brace_pattern_glob_and_joined_urls(dataset):
    directory, _ = dataset
    from_index = resolve_urls(str(directory), "val")
    assert from_index == [str(directory / f"val-{i:06d}.tar") for i in range(4)]
    assert resolve_urls(str(directory / "val-{000000..000003}.tar"), "val") == from_index
    assert resolve_urls(str(directory / "val-*.tar"), "val") == from_index
    joined = f"{directory}/val-000000.tar::{directory}/val-000001.tar"
    assert resolve_urls(joined, "val") == from_index[:2]


def test_remote_urls_and_pipe_commands_pass_unchecked():
    assert resolve_urls("pipe:cat /nowhere/train-{0..1}.tar", "train") == [
        "pipe:cat /nowhere/train-0.tar",
        "pipe:cat /nowhere/train-1.tar",
    ]
    assert resolve_urls("https://example.org/train-0.tar", "train") == ["https://example.org/train-0.tar"]


def test_a_list_is_one_url_list_per_dataset(dataset):
    directory, _ = dataset
    datasets = resolve_datasets([str(directory), str(directory / "train-000000.tar")], "train")
    assert [len(urls) for urls in datasets] == [8, 1]


def test_directory_without_index_uses_shard_names(tmp_path, dataset):
    directory, _ = dataset
    (tmp_path / "train-000000.tar").write_bytes((directory / "train-000000.tar").read_bytes())
    assert resolve_urls(str(tmp_path), "train") == [str(tmp_path / "train-000000.tar")]


@pytest.mark.parametrize("name", ["missing-{000000..000001}.tar", "missing-*.tar", "missing.tar"])
def test_a_local_path_matching_nothing_fails_with_its_name(tmp_path, name):
    with pytest.raises(FileNotFoundError, match="missing"):
        resolve_urls(str(tmp_path / name), "train")


def test_empty_split_and_stale_index_fail(tmp_path):
    with pytest.raises(FileNotFoundError, match="no 'val' shards"):
        resolve_urls(str(tmp_path), "val")
    index = {"splits": {"val": {"num_samples": 3, "shards": ["val-000000.tar"]}}}
    (tmp_path / "index.json").write_text(json.dumps(index))
    with pytest.raises(FileNotFoundError, match="missing shards"):
        resolve_urls(str(tmp_path), "val")
    (tmp_path / "index.json").write_text('{"splits": {"val": ')  # a run cut short while writing it
    with pytest.raises(DataError, match=r"index.json: not readable JSON \(Expecting value"):
        resolve_urls(str(tmp_path), "val")


def test_datamodule_fails_at_setup_not_in_a_worker(tmp_path, dataset):
    directory, _ = dataset
    module = RigDataModule(train=str(tmp_path / "typo-{0..3}.tar"), val=str(directory))
    with pytest.raises(FileNotFoundError, match="typo-0.tar"):
        module.setup("fit")
    with pytest.raises(ValueError, match="needs|no test data"):
        RigDataModule(train=str(directory)).setup("test")
    with pytest.raises(ValueError, match="train_weights"):
        RigDataModule(train=[str(directory)], train_weights=[0.5, 0.5]).setup("fit")
    one_shard = RigDataModule(train=str(directory / "train-000000.tar"), resampled=False)
    one_shard.trainer = fake_trainer(rank=0, world_size=2)
    with pytest.raises(ValueError, match="one shard per rank"):
        one_shard.setup("fit")
    with pytest.raises(ValueError, match="pose_probability"):
        RigDataModule(train=str(directory), pose_probability=1.5)
