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
def one_thread(single_thread):
    """Every model test runs on one intra-op thread (tests/conftest.py says why)."""
