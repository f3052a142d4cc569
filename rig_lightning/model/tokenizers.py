"""Tokenizers: lift points (with normals) and joints (with their parents) to width-d tokens."""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn

from .layers import mlp


class FourierFeatures(nn.Module):
    """xyz (..., 3) -> (..., 3 + 6F): the coordinates, then sin and cos of 2^k * pi * xyz for
    k = 0..F-1 (F = 0: the coordinates alone, the paper's tokenizers).

    An MLP on raw coordinates learns smooth functions of position first (spectral bias), so
    telling joints 0.03 apart takes it many steps; the sinusoids hand it those scales at once
    (docs/learning_speed.md measures what this buys).
    """

    def __init__(self, num_frequencies: int):
        super().__init__()
        self.out_width = 3 + 6 * num_frequencies
        self.register_buffer("frequencies", math.pi * 2.0 ** torch.arange(num_frequencies), persistent=False)

    def forward(self, xyz: Tensor) -> Tensor:
        if not len(self.frequencies):
            return xyz
        angles = (xyz[..., None] * self.frequencies.to(xyz.dtype)).flatten(-2)  # (..., 3F)
        return torch.cat([xyz, angles.sin(), angles.cos()], dim=-1)


class ShapeTokenizer(nn.Module):
    """H = MLP(concat(S, N)): (B, L, 3) points and normals -> (B, L, d) shape tokens.

    With `use_normals=False` (ablation) the MLP sees the points alone and normals are ignored.
    Points go through `FourierFeatures` first (normals are directions: they stay as they are).
    """

    def __init__(self, width: int, hidden: int, use_normals: bool, num_frequencies: int = 0):
        super().__init__()
        self.use_normals = use_normals
        self.features = FourierFeatures(num_frequencies)
        self.mlp = mlp(self.features.out_width + (3 if use_normals else 0), hidden, width)

    def forward(self, points: Tensor, normals: Tensor | None) -> Tensor:
        x = self.features(points)
        return self.mlp(torch.cat([x, normals], dim=-1) if self.use_normals else x)


class SkeletonTokenizer(nn.Module):
    """T_k = MLP(concat(E(j_k), pos(k), E(j_parent), pos(parent))).

    E is a joint MLP (Fourier features of xyz -> hidden -> d, see `FourierFeatures`) shared by
    the joint and its parent; pos is a learned
    embedding of the joint's index in BFS order with max_joints + 1 entries (the extra index is
    the end-of-skeleton step of the fusing module). The root has no parent: it is tokenized with
    itself as its parent (its own position and index), the same "parent is itself" convention as
    the stop decision.
    """

    def __init__(self, width: int, hidden: int, max_joints: int, num_frequencies: int = 0):
        super().__init__()
        features = FourierFeatures(num_frequencies)
        self.embed_joint = nn.Sequential(features, mlp(features.out_width, hidden, width))
        self.pos = nn.Embedding(max_joints + 1, width)
        self.mlp = mlp(4 * width, width, width)

    def forward(self, joints: Tensor, index: Tensor, parent_joints: Tensor, parent_index: Tensor) -> Tensor:
        """(B, S, 3) joints, (B, S) indices, their parents' (B, S, 3) joints and (B, S) indices
        -> (B, S, d) tokens."""
        x = torch.cat(
            [
                self.embed_joint(joints),
                self.pos(index),
                self.embed_joint(parent_joints),
                self.pos(parent_index),
            ],
            dim=-1,
        )
        return self.mlp(x)

    def tokenize(self, joints: Tensor, parents: Tensor) -> Tensor:
        """Tokens of whole (B, S, 3) skeletons with (B, S) parents (-1: root or padding, both
        tokenized with themselves as parent)."""
        index = torch.arange(joints.shape[1], device=joints.device).expand(joints.shape[:2])
        parent_index = torch.where(parents < 0, index, parents)
        parent_joints = joints.gather(1, parent_index[..., None].expand_as(joints))
        return self(joints, index, parent_joints, parent_index)
