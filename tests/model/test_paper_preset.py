"""The paper-size network builds, runs a training forward and generates on a CPU."""

from __future__ import annotations

import pytest
import torch

from rig_lightning.model import RigAnything

from .model_helpers import random_batch


@pytest.mark.slow
def test_paper_preset_shapes():
    torch.manual_seed(0)
    model = RigAnything.from_preset("paper")
    n_params = sum(p.numel() for p in model.parameters())
    print(f"paper preset: {n_params / 1e6:.1f} M parameters")
    assert 150e6 < n_params < 200e6  # 12 x 12.6 M in the transformer, the rest in the heads
    batch = random_batch(1024, 64, [9], seed=0)
    with torch.no_grad():
        losses = model(**batch)
    assert all(torch.isfinite(v) for v in losses.values())
    model.eval()
    (skeleton,) = model.generate(
        batch["points"],
        batch["normals"],
        max_joints=3,
        min_joints=3,
        generator=torch.Generator().manual_seed(0),
    )
    assert skeleton.joints.shape == (3, 3) and skeleton.parents.tolist()[0] == -1
    (weights,) = model.skin_weights(batch["points"], batch["normals"], [skeleton])
    assert weights.shape == (1024, 3)
