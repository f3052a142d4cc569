"""Heads on top of the transformer: pairwise scorers (connectivity C, skinning G), the
deterministic next-joint regressor (the "l2" ablation of the diffusion head) and the joint
anchor that both joint heads can predict offsets from."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from .layers import mlp


class PairScorer(nn.Module):
    """score(a_i, b_j) = Linear(GELU(W [a_i; b_j] + bias)) for every pair (i, j).

    The first layer of the 2-layer MLP on the concatenation is split into W_a a_i + W_b b_j, so
    each side is projected once and only the (N, M, hidden) sum goes through GELU and the output.
    """

    def __init__(self, width: int, hidden: int):
        super().__init__()
        self.proj_a = nn.Linear(width, hidden)
        self.proj_b = nn.Linear(width, hidden, bias=False)
        self.out = nn.Linear(hidden, 1)

    def forward(self, a: Tensor, b: Tensor) -> Tensor:
        """(B, N, d) and (B, M, d) -> (B, N, M) scores."""
        h = self.proj_a(a)[:, :, None] + self.proj_b(b)[:, None, :]  # (B, N, M, hidden)
        return self.out(F.gelu(h)).squeeze(-1)


class L2JointHead(nn.Module):
    """Regresses the next joint from its context with an MLP, trained with MSE (in units of
    metric coordinates times `joint_scale`, like the diffusion head). Same interface as
    `DiffusionJointHead`; `sample` ignores temperature and generator."""

    def __init__(self, context_width: int, width: int, depth: int, joint_scale: float):
        super().__init__()
        self.joint_scale = joint_scale
        self.mlp = mlp(context_width, *([width] * depth), 3)

    def loss(self, context: Tensor, joints: Tensor) -> Tensor:
        return F.mse_loss(self.mlp(context).float(), (joints * self.joint_scale).float())

    def sample(self, context: Tensor, temperature: float = 1.0, generator=None) -> Tensor:
        return self.mlp(context) / self.joint_scale


class JointAnchor(nn.Module):
    """A point to predict the next joint from: the mean of the input points weighted by a
    softmax of context-to-shape-feature scores.

    A joint sits inside the shape, near the middle of the surface around it, so a weighted mean
    of the surface points nearby is already close to it: choosing *where* is then an attention
    pattern over the shape features, which the transformer forms quickly, instead of absolute
    coordinates written into the context (docs/learning_speed.md measures the difference). The
    joint head models the offset of the joint from its anchor; the anchor is a convex
    combination of the points, so it lies in their bounding box.
    """

    def __init__(self, width: int):
        super().__init__()
        self.query = nn.Linear(width, width)
        self.key = nn.Linear(width, width, bias=False)

    def forward(self, context: Tensor, shape: Tensor, points: Tensor) -> Tensor:
        """(B, N, d) contexts, (B, L, d) shape features, (B, L, 3) points -> (B, N, 3) anchors."""
        scores = self.query(context) @ self.key(shape).transpose(1, 2)  # (B, N, L)
        weights = (scores.float() / math.sqrt(context.shape[-1])).softmax(-1)
        return weights.to(points.dtype) @ points


class JointPointer(nn.Module):
    """PROTOTYPE: a categorical over the L input points and "end" for the next joint."""

    def __init__(self, width: int, spread: float = 0.02):
        super().__init__()
        self.spread = spread
        self.query = nn.Linear(width, width)
        self.key = nn.Linear(width, width, bias=False)
        self.end_key = nn.Parameter(torch.zeros(width))
        self.condition = nn.Linear(width, width)

    def logits(self, context: Tensor, shape: Tensor) -> Tensor:
        """(B, N, d) contexts, (B, L, d) shape features -> (B, N, L + 1); the last is "end"."""
        keys = torch.cat([self.key(shape), self.end_key.expand(len(shape), 1, -1)], dim=1)
        return (self.query(context) @ keys.transpose(1, 2)).float() / math.sqrt(context.shape[-1])

    def targets(self, joints: Tensor, real: Tensor, points: Tensor) -> Tensor:
        """(B, N, L + 1) target distribution: the points nearest each real joint, else "end"."""
        near = (-torch.cdist(joints.float(), points.float()) / self.spread).softmax(-1)
        end = real.new_zeros(*real.shape, 1).float()
        near = torch.cat([near, end], dim=-1)
        return torch.where(real[..., None], near, F.one_hot(near.new_full(real.shape, near.shape[-1] - 1).long(), near.shape[-1]).float())

    def conditioned(self, context: Tensor, feature: Tensor) -> Tensor:
        return context + self.condition(feature)
