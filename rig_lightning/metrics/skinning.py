"""Skinning metrics over a data set (weights over the GT skeleton's joints)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

from rig_lightning.metrics import functional as F
from rig_lightning.metrics._base import ShapeAverage, check_batch


class SkinningMetrics(ShapeAverage):
    """RigNet's skinning metrics (docs/metrics.md), averaged over shapes.

    ``compute()`` returns a dict of floats: ``skin_precision``, ``skin_recall``, ``skin_avg_l1``,
    ``skin_max_l1`` and ``num_shapes``. ``rel_threshold`` is the sparsifier factor (RigNet: 0.5):
    predicted weights below ``rel_threshold`` times their vertex's maximum are zeroed. A shape
    with no vertex of valid GT weights (rows summing to 1 within 0.01) has nothing to score and
    is skipped (not counted in ``num_shapes``).
    """

    score_names = ("skin_precision", "skin_recall", "skin_avg_l1", "skin_max_l1")

    def __init__(self, rel_threshold: float = 0.5, **kwargs) -> None:
        super().__init__(**kwargs)
        self.rel_threshold = rel_threshold

    def update(self, pred_weights: Sequence[torch.Tensor], gt_weights: Sequence[torch.Tensor]) -> None:
        """A batch of shapes: per shape ``[V, K]`` predicted and GT weights (same joint order)."""
        check_batch(pred_weights, gt_weights)
        scores = (F.skinning_scores(p, g, self.rel_threshold) for p, g in zip(pred_weights, gt_weights))
        self._accumulate(
            {f"skin_{key}": value for key, value in s.items()}
            for s in scores
            if not math.isnan(s["precision"])
        )

    def compute(self) -> dict[str, float]:
        return {**self._averages(), "num_shapes": float(int(self.num_scored))}
