"""Fixtures of the data tests: a real shard dataset on disk, and a clean rank environment."""

from __future__ import annotations

import os

import pytest

from .data_assets import write_dataset


@pytest.fixture(scope="session")
def dataset(tmp_path_factory):
    """(directory, keys per split) of the main test dataset: 8 train shards, 4 val shards."""
    directory = tmp_path_factory.mktemp("dataset")
    return directory, write_dataset(directory)


@pytest.fixture(autouse=True)
def _restore_rank_env():
    """Tests set RANK / WORLD_SIZE (directly or through setup); never leak them."""
    saved = {name: os.environ.get(name) for name in ("RANK", "WORLD_SIZE")}
    yield
    for name, value in saved.items():
        if value is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = value
