"""Connectivity metrics over a data set: predicted parents on the ground-truth joints."""

from __future__ import annotations

from collections.abc import Sequence

import torch

from rig_lightning.metrics import functional as F
from rig_lightning.metrics._base import ShapeAverage, check_batch


class ConnectivityMetrics(ShapeAverage):
    """RigNet's connectivity metrics (docs/metrics.md), averaged over shapes.

    The joints are the GT joints; only the parents are predicted. ``compute()`` returns a dict of
    floats: ``connectivity_accuracy`` (Class. Acc.), ``connectivity_cd_b2b``,
    ``connectivity_edit_distance`` and ``num_shapes``.
    """

    score_names = ("connectivity_accuracy", "connectivity_cd_b2b", "connectivity_edit_distance")

    def update(
        self,
        pred_parents: Sequence[torch.Tensor],
        gt_joints: Sequence[torch.Tensor],
        gt_parents: Sequence[torch.Tensor],
    ) -> None:
        """A batch of shapes: per shape ``[G]`` predicted parents, ``[G, 3]``, ``[G]``."""
        check_batch(pred_parents, gt_joints, gt_parents)
        self._accumulate(
            {
                "connectivity_accuracy": F.connectivity_accuracy(pp, gp),
                "connectivity_cd_b2b": F.cd_b2b(gj, pp, gj, gp),
                "connectivity_edit_distance": F.tree_edit_distance(pp, gp),
            }
            for pp, gj, gp in zip(pred_parents, gt_joints, gt_parents)
        )

    def compute(self) -> dict[str, float]:
        return {**self._averages(), "num_shapes": float(int(self.num_scored))}
