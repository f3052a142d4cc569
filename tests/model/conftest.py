"""Fixtures of the model tests."""

from __future__ import annotations

import pytest
import torch

from rig_lightning.model import RigAnything


@pytest.fixture
def tiny() -> RigAnything:
    """The tiny preset with fixed initial weights."""
    torch.manual_seed(0)
    return RigAnything.from_preset("tiny").eval()


@pytest.fixture(autouse=True)
def single_thread():
    """Run the model tests on one intra-op thread. Their tensors are small, and on a busy
    2-core machine two OpenMP threads that wait for each other made tiny-model generation
    ~50x slower (seconds instead of tenths)."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
