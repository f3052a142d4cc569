"""Shared base of the metric classes: per-shape scores averaged over shapes, DDP-safe."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

import torch
from torchmetrics import Metric


class ShapeAverage(Metric):
    """Sums per-shape scores in scalar states; :meth:`compute` divides by the number of shapes.

    Every state is a 0-d tensor reduced by ``sum``, so syncing is one all-reduce per state and
    works on gloo even for a rank that never called ``update`` (a list state would not: see
    docs/metrics.md). Sums are float64 so that the order of accumulation (per rank, then across ranks)
    changes the result only at rounding level. Subclasses name their scores in ``score_names``.
    """

    is_differentiable = False
    higher_is_better = None
    full_state_update = False
    score_names: tuple[str, ...] = ()

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        for name in self.score_names:
            zero = torch.zeros((), dtype=torch.float64)
            self.add_state(f"sum_{name}", zero, dist_reduce_fx="sum")
        self.add_state("num_scored", torch.zeros((), dtype=torch.int64), dist_reduce_fx="sum")

    def _accumulate(self, scores: Iterable[Mapping[str, float]]) -> None:
        """Add a batch of per-shape score dicts (keys: ``score_names``)."""
        scores = list(scores)
        for name in self.score_names:
            state = getattr(self, f"sum_{name}")
            state += math.fsum(s[name] for s in scores)
        self.num_scored += len(scores)

    def _averages(self) -> dict[str, float]:
        """Mean of each score over the scored shapes (``nan`` if there is none)."""
        count = int(self.num_scored)
        return {
            name: getattr(self, f"sum_{name}").item() / count if count else math.nan
            for name in self.score_names
        }


def check_batch(*lists) -> int:
    """The common length of the per-shape lists of one ``update`` call."""
    lengths = {len(x) for x in lists}
    if len(lengths) != 1:
        raise ValueError(f"per-shape lists of one batch differ in length: {sorted(lengths)}")
    return lengths.pop()
