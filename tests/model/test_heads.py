"""The joint anchor: a softmax-weighted mean of the input points, by hand."""

from __future__ import annotations

import torch

from rig_lightning.model import RigAnything
from rig_lightning.model.heads import JointAnchor


def test_anchor_is_the_point_the_context_scores_highest_or_the_mean():
    width = 4
    anchor = JointAnchor(width)
    points = torch.tensor([[[0.1, 0.2, 0.3], [-0.4, 0.0, 0.2], [0.3, -0.3, -0.1], [0.0, 0.5, 0.0]]])
    shape = torch.eye(width)[None]  # point i's feature is e_i
    with torch.no_grad():
        anchor.key.weight.copy_(torch.eye(width))
        anchor.query.weight.copy_(100 * torch.eye(width))
        anchor.query.bias.zero_()
    context = torch.eye(width)[None, [2, 0]]  # (1, 2, d): contexts e_2 and e_0
    # scores 100 / sqrt(4) = 50 for the matching point, 0 for the others: softmax ~ one-hot
    torch.testing.assert_close(anchor(context, shape, points), points[:, [2, 0]], atol=1e-6, rtol=0)
    with torch.no_grad():
        anchor.query.weight.zero_()  # every score 0: uniform weights
    torch.testing.assert_close(anchor(context, shape, points)[0, 0], points[0].mean(0))


def test_anchored_joint_is_the_head_offset_plus_the_anchor():
    torch.manual_seed(0)
    model = RigAnything.from_preset("tiny", joint_anchor=True).eval()
    context, shape = torch.randn(3, 64), torch.randn(3, 10, 64)
    points = torch.rand(3, 10, 3) - 0.5
    joint = model.sample_joint(context, shape, points, 1.0, torch.Generator().manual_seed(5))
    offset = model.joint_head.sample(context, 1.0, torch.Generator().manual_seed(5))
    anchors = model.anchor(context[:, None], shape, points)[:, 0]
    torch.testing.assert_close(joint, offset + anchors)
    # the anchors are convex combinations of each sequence's own points
    assert (anchors >= points.amin(1) - 1e-6).all() and (anchors <= points.amax(1) + 1e-6).all()
