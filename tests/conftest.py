"""Fixtures shared across the test folders: small real shard sets on disk."""
from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def synthetic_shards(tmp_path_factory) -> Path:
    """A dataset directory of 48 procedural assets (every category), shards of 8 samples,
    with train/val/test splits: the same data the quickstart trains on, only fewer."""
    from data_tools.synth import run_synth

    out = tmp_path_factory.mktemp("synthetic")
    run_synth(out, num=48, seed=123, shard_size=8, workers=2)
    return out
