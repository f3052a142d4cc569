"""Helpers for the model tests: random batches in the contract's layout and a synthetic rig."""

from __future__ import annotations

import torch
import torch.nn.functional as F

from rig_lightning.model import RigAnything


def random_batch(num_points: int, max_joints: int, counts: list[int], seed: int = 0) -> dict:
    """A batch as docs/contracts.md describes it, with random trees of the given sizes."""
    g = torch.Generator().manual_seed(seed)
    batch_size = len(counts)
    points = torch.rand(batch_size, num_points, 3, generator=g) - 0.5
    normals = F.normalize(torch.randn(batch_size, num_points, 3, generator=g), dim=-1)
    joints = torch.zeros(batch_size, max_joints, 3)
    parents = torch.full((batch_size, max_joints), -1, dtype=torch.long)
    for b, k in enumerate(counts):
        joints[b, :k] = torch.rand(k, 3, generator=g) - 0.5
        for i in range(1, k):
            parents[b, i] = int(torch.randint(0, i, (1,), generator=g))
    num_joints = torch.tensor(counts)
    own = torch.arange(max_joints)[None, None] < num_joints[:, None, None]
    logits = torch.randn(batch_size, num_points, max_joints, generator=g)
    skin = logits.masked_fill(~own, float("-inf")).softmax(-1)
    return dict(
        points=points,
        normals=normals,
        joints=joints,
        parents=parents,
        num_joints=num_joints,
        skin_targets=skin,
    )


def stick_rig(num_points: int, seed: int = 0) -> dict:
    """A 6-joint creature (root, spine, leg, head, two arms) in BFS order, with surface points
    on tubes of radius 0.04 around its bones, radial normals and linear skin weights."""
    g = torch.Generator().manual_seed(seed)
    joints = torch.tensor(
        [
            [0.0, -0.1, 0.0],
            [0.0, 0.15, 0.0],
            [0.0, -0.4, 0.0],
            [0.0, 0.35, 0.0],
            [-0.3, 0.15, 0.0],
            [0.3, 0.15, 0.05],
        ]
    )
    parents = torch.tensor([-1, 0, 0, 1, 1, 1])
    bone = torch.randint(1, len(joints), (num_points,), generator=g)  # child joint of the bone
    head, tail = joints[parents[bone]], joints[bone]
    t = torch.rand(num_points, 1, generator=g)
    axis = F.normalize(tail - head, dim=-1)
    radial = torch.randn(num_points, 3, generator=g)
    radial = F.normalize(radial - (radial * axis).sum(-1, keepdim=True) * axis, dim=-1)
    points = head + t * (tail - head) + 0.04 * radial
    skin = torch.zeros(num_points, len(joints))
    rows = torch.arange(num_points)
    skin[rows, parents[bone]] = 1 - t[:, 0]
    skin[rows, bone] += t[:, 0]
    return dict(points=points, normals=radial, joints=joints, parents=parents, skin=skin)


def randomize_head(model: RigAnything, std: float = 0.05) -> RigAnything:
    """Replace the diffusion head's zero init by small random weights, so that sampled joints
    depend on the context (a freshly built head predicts eps = 0 whatever the context)."""
    g = torch.Generator().manual_seed(123)
    with torch.no_grad():
        for layer in model.joint_head.zero_init_layers():
            layer.weight.copy_(torch.randn(layer.weight.shape, generator=g) * std)
    return model
