"""Heads on top of the transformer: pairwise scorers (connectivity C, skinning G), the
deterministic next-joint regressor (the "l2" ablation of the diffusion head) and the joint
pointer whose chosen point both joint heads can predict offsets from."""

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


class JointPointer(nn.Module):
    """Where the next joint is, as a choice among the input points: a categorical over the L
    points and "end", then the joint head models the joint's offset from the chosen point.

    A joint lies inside the shape, near the surface points around it. Which of them is the
    next joint's is a classification of the shape features against the context (an attention
    pattern, which the transformer forms quickly), and its several answers (the sibling joints
    BFS may put next) stay several answers: a drawn point picks one sibling, and the offset
    left to the joint head is short and has one mode. Regressing a point (a weighted mean of
    the points, or the head on absolute coordinates at high noise) learns the siblings' mean
    instead, in the empty space between them (docs/learning_speed.md measures both).
    """

    def __init__(self, width: int, spread: float = 0.02):
        super().__init__()
        self.spread = spread  # metric units: how fast a point's target weight falls with distance
        self.query = nn.Linear(width, width)
        self.key = nn.Linear(width, width, bias=False)
        self.end_key = nn.Parameter(torch.zeros(width))  # the key of the "end" candidate
        self.condition = nn.Linear(width, width)  # the chosen point's feature, into the context

    def logits(self, context: Tensor, shape: Tensor) -> Tensor:
        """(B, N, d) contexts, (B, L, d) shape features -> (B, N, L + 1) float logits; column L
        is "end"."""
        keys = torch.cat([self.key(shape), self.end_key.expand(len(shape), 1, -1)], dim=1)
        scores = self.query(context) @ keys.transpose(1, 2)  # (B, N, L + 1)
        return scores.float() / math.sqrt(context.shape[-1])

    def target(self, joints: Tensor, real: Tensor, points: Tensor) -> Tensor:
        """The distribution the logits learn, (B, N, L + 1), for (B, N, 3) target joints of
        which `real` (B, N) are joints and the rest end steps, and (B, L, 3) points: a softmax
        of -distance / spread over the points for a joint (the nearest points, nearly equally
        when nearly equally near), "end" alone for an end step."""
        near = (-torch.cdist(joints.float(), points.float()) / self.spread).softmax(-1)
        end = near.new_zeros(points.shape[1] + 1)
        end[-1] = 1
        return torch.where(real[..., None], F.pad(near, (0, 1)), end)

    def conditioned(self, context: Tensor, feature: Tensor) -> Tensor:
        """The joint head's context for an offset from a chosen point: (N, d) contexts plus a
        projection of the (N, d) shape features of their points."""
        return context + self.condition(feature)
