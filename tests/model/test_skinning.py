"""Skin weights for the input points and for arbitrary query points."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from rig_lightning.model import RigAnything, Skeleton

from .model_helpers import random_batch


def skeletons_of(batch) -> list[Skeleton]:
    return [
        Skeleton(batch["joints"][b, :k], batch["parents"][b, :k])
        for b, k in enumerate(batch["num_joints"].tolist())
    ]


def test_rows_are_distributions_for_arbitrary_queries(tiny):
    batch = random_batch(40, 8, [5, 1, 8], seed=0)
    g = torch.Generator().manual_seed(1)
    query = [torch.randn(q, 3, generator=g) for q in (7, 130, 1)]  # inside and outside the box
    normals = [F.normalize(torch.randn(len(q), 3, generator=g), dim=-1) for q in query]
    weights = tiny.skin_weights(batch["points"], batch["normals"], skeletons_of(batch), query, normals)
    for w, q, k in zip(weights, query, [5, 1, 8]):
        assert w.shape == (len(q), k)
        assert torch.all(w >= 0)
        torch.testing.assert_close(w.sum(-1), torch.ones(len(q)))


def test_query_equal_to_points_gives_the_default(tiny):
    batch = random_batch(40, 8, [5, 3], seed=2)
    args = batch["points"], batch["normals"], skeletons_of(batch)
    default = tiny.skin_weights(*args)
    queried = tiny.skin_weights(*args, query=batch["points"], query_normals=batch["normals"])
    for a, b in zip(default, queried):
        assert a.shape == (40, len(b[0]))
        torch.testing.assert_close(a, b, atol=1e-5, rtol=0)


def test_skinning_matches_the_training_pass_and_ignores_batch_padding(tiny):
    batch = random_batch(24, 8, [6, 2], seed=3)
    weights = tiny.skin_weights(batch["points"], batch["normals"], skeletons_of(batch))
    with torch.no_grad():
        shape, out = tiny.encode(
            batch["points"], batch["normals"], batch["joints"][:, :6], batch["parents"][:, :6]
        )
        logits = tiny.skin(shape, out[:, 1:])  # (B, L, 6)
    torch.testing.assert_close(weights[0], logits[0].softmax(-1), atol=1e-5, rtol=0)
    torch.testing.assert_close(weights[1], logits[1, :, :2].softmax(-1), atol=1e-5, rtol=0)
    alone = tiny.skin_weights(batch["points"][1:], batch["normals"][1:], skeletons_of(batch)[1:])
    torch.testing.assert_close(alone[0], weights[1], atol=1e-5, rtol=0)


def test_skinning_without_normals():
    torch.manual_seed(0)
    model = RigAnything.from_preset("tiny", use_normals=False).eval()
    batch = random_batch(20, 4, [3], seed=4)
    query = torch.rand(1, 9, 3) - 0.5
    (w,) = model.skin_weights(batch["points"], None, skeletons_of(batch), query)
    assert w.shape == (9, 3)
    torch.testing.assert_close(w.sum(-1), torch.ones(9))
