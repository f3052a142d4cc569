"""Tiny rigged shapes for the report's tests: bars along x with two bones, written as shards."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from rig_lightning.io.shards import Asset, DatasetWriter
from rig_lightning.metrics.functional import feature_size
from rig_lightning.rig import Rig

BAR_JOINTS = np.array([[-1.0, 0, 0], [0, 0, 0], [1, 0, 0]], np.float32)  # root, middle, leaf at the tip
BAR_PARENTS = np.array([-1, 0, 1])


def by_nearest_bone_by_hand(x: np.ndarray) -> np.ndarray:
    """One-hot weights (V, 3) of bar vertices at `x`: joint 0 moves the bone over x < 0 (to its
    child at 0), joint 1 the bone over 0 <= x < 1 (ties at 0 go to the higher joint), the leaf
    joint 2 what lies at or past its tip x = 1 (as near its point as the bone's end)."""
    owner = np.where(x < 0, 0, np.where(x < 1, 1, 2))
    return np.eye(3, dtype=np.float32)[owner]


def bar_asset(key: str, category: str, package: str | None = None) -> Asset:
    """A 2 x 0.2 x 0.2 box along x (subdivided), the bar skeleton, GT weights one-hot by nearest bone."""
    box = trimesh.creation.box(extents=[2.0, 0.2, 0.2]).subdivide().subdivide()
    vertices, faces = np.asarray(box.vertices, np.float32), np.asarray(box.faces, np.int32)
    weights = by_nearest_bone_by_hand(vertices[:, 0])
    extra = {} if package is None else {"package": package}
    return Asset(
        key,
        vertices,
        faces,
        Rig(BAR_JOINTS, BAR_PARENTS, weights=weights),
        category=category,
        source=f"{package or 'hand'}/{key}.obj",
        license="CC0-1.0",
        feature_size=feature_size(vertices, faces, BAR_JOINTS, BAR_PARENTS),
        extra=extra,
    )


def write_bars(
    folder: Path, categories: dict[str, int], split: str = "test", package: str | None = None
) -> Path:
    """A dataset folder with `count` bars of each category, all in `split`."""
    with DatasetWriter(folder, shard_size=64) as writer:
        for category, count in categories.items():
            for i in range(count):
                writer.write(bar_asset(f"{category}_{i}", category, package), split=split)
    return folder
