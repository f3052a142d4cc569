"""Conversion of metric inputs (numpy arrays, torch tensors on any device, lists) to numpy."""

from __future__ import annotations

import numpy as np


def to_numpy(x) -> np.ndarray:
    if hasattr(x, "detach"):  # torch tensor, possibly on an accelerator
        x = x.detach().cpu().numpy()
    return np.asarray(x)


def points_array(x) -> np.ndarray:
    """``[N, 3]`` float64 (an empty input gives ``[0, 3]``)."""
    return to_numpy(x).astype(np.float64).reshape(-1, 3)


def parents_array(x, num_joints: int | None = None) -> np.ndarray:
    """``[K]`` int64 parent indices (``-1`` for a root), checked against ``num_joints`` if given."""
    parents = to_numpy(x).astype(np.int64).reshape(-1)
    num_joints = len(parents) if num_joints is None else num_joints
    if len(parents) != num_joints:
        raise ValueError(f"{len(parents)} parents for {num_joints} joints")
    if parents.size and (parents.min() < -1 or parents.max() >= num_joints):
        raise ValueError("parent indices must be -1 (root) or a joint index")
    return parents
