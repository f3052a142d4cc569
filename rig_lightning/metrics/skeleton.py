"""Skeleton metrics over a data set: joint IoU / precision / recall, chamfer distances, TED."""

from __future__ import annotations

from collections.abc import Sequence

import torch

from rig_lightning.metrics import functional as F
from rig_lightning.metrics._base import ShapeAverage, check_batch


class SkeletonMetrics(ShapeAverage):
    """RigNet's skeleton metrics (docs/metrics.md), averaged over shapes.

    ``compute()`` returns a dict of floats: ``iou``, ``precision``, ``recall``, ``cd_j2j``,
    ``cd_j2b``, ``cd_b2b``, ``edit_distance`` (means over the valid shapes), ``num_shapes`` (all
    shapes seen) and ``num_invalid`` (shapes with no predicted joint: left out of the means).
    Inputs must be in the metric frame (longest bounding-box side 1).
    """

    score_names = ("iou", "precision", "recall", "cd_j2j", "cd_j2b", "cd_b2b", "edit_distance")

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.add_state("num_invalid", torch.zeros((), dtype=torch.int64), dist_reduce_fx="sum")

    def update(
        self,
        pred_joints: Sequence[torch.Tensor],
        pred_parents: Sequence[torch.Tensor],
        gt_joints: Sequence[torch.Tensor],
        gt_parents: Sequence[torch.Tensor],
        tolerance: Sequence[torch.Tensor],
    ) -> None:
        """A batch of skeletons: per shape ``[P, 3]``, ``[P]``, ``[G, 3]``, ``[G]``, ``[G]``
        (``tolerance`` is the GT joints' feature size)."""
        check_batch(pred_joints, pred_parents, gt_joints, gt_parents, tolerance)
        scores = []
        for pj, pp, gj, gp, tol in zip(pred_joints, pred_parents, gt_joints, gt_parents, tolerance):
            if len(pj) == 0:
                self.num_invalid += 1
            else:
                scores.append(F.skeleton_scores(pj, pp, gj, gp, tol))
        self._accumulate(scores)

    def compute(self) -> dict[str, float]:
        num_invalid = int(self.num_invalid)
        return {
            **self._averages(),
            "num_shapes": float(int(self.num_scored) + num_invalid),
            "num_invalid": float(num_invalid),
        }
