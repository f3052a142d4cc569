"""One shard asset -> one training example (numpy), and examples -> a batch of tensors.

The steps for one asset (docs/data_pipeline.md):

1. BFS serialisation of the rig, siblings in random order (training), index order (eval) or
   spatial order (`sibling_order="spatial"`: by position along `SPATIAL_AXIS`, measured on the
   joints the network sees, so after step 3, when it reorders the example once more);
2. `num_points` area-weighted surface samples with face normals and interpolated skin weights;
3. with probability `pose_probability` (training only) the paper's pose augmentation: a random
   rotation of up to `max_angle` degrees per joint, applied down the tree to the samples by
   linear blend skinning; then points and joints are re-normalised to the metric frame
   (`Frame.of(points)`), so they stay in the model input frame, and feature sizes are scaled
   by the same factor.

The batch layout is docs/contracts.md; joints are padded to `max_joints`.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np
import torch

from rig_lightning.data.sampling import Surface
from rig_lightning.io.shards import Asset
from rig_lightning.rig import Frame, bfs_order, pose_augment, reindex_parents

SiblingOrder = Literal["index", "random", "spatial"]
SIBLING_ORDERS = get_args(SiblingOrder)
# The spatial order's key: x (the creature's left) first, then up, then forward (the synthetic
# creatures' and glTF's axes). Left and right siblings differ most along x; siblings on the
# mirror plane (a neck and a tail) differ along y and z, which then decide.
SPATIAL_AXIS = np.array([1.0, 0.5, 0.25])


class TooManyJoints(ValueError):
    """An asset with more joints than the batch has room for (skipped and counted)."""


@dataclass(frozen=True)
class ExampleConfig:
    """How assets become examples."""

    num_points: int = 512
    max_joints: int = 64
    sibling_order: SiblingOrder = "index"  # in the BFS serialisation
    pose_probability: float = 0.0
    max_angle: float = 45.0  # degrees
    keep_mesh: bool = False  # carry the (unposed) mesh too, for metrics on its vertices

    def __post_init__(self) -> None:
        if self.sibling_order not in SIBLING_ORDERS:
            raise ValueError(f"sibling_order {self.sibling_order!r} must be one of {SIBLING_ORDERS}")
        if self.num_points < 1 or self.max_joints < 1:
            raise ValueError(
                f"num_points ({self.num_points}) and max_joints ({self.max_joints}) must be >= 1"
            )
        if not 0 <= self.pose_probability <= 1 or self.max_angle < 0:
            raise ValueError(
                f"pose_probability {self.pose_probability} must lie in [0, 1] and "
                f"max_angle {self.max_angle} must be >= 0"
            )


@dataclass
class Example:
    """One asset ready for collation. `order[new] = old` maps joints back to the stored rig and
    `scale` is the factor the pose re-normalisation applied to lengths (1 when not posed)."""

    key: str
    points: np.ndarray  # (L, 3) float32
    normals: np.ndarray  # (L, 3) float32, unit
    joints: np.ndarray  # (K, 3) float32, BFS order
    parents: np.ndarray  # (K,) int64, parent < child, -1 for the root
    skin: np.ndarray  # (L, K) float32, rows sum to 1
    feature_size: np.ndarray  # (K,) float32, NaN when the shard stores none
    order: np.ndarray  # (K,) int64
    scale: float
    # with keep_mesh: vertices (V, 3), faces (F, 3) and vertex skin (V, K) in BFS joint order
    mesh: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None


def key_generator(seed: int, key: str) -> np.random.Generator:
    """A generator that depends only on (seed, key): evaluation samples look the same in every
    run, rank and worker. (Python's `hash` of a string changes per process; blake2b does not.)"""
    digest = int.from_bytes(hashlib.blake2b(key.encode(), digest_size=8).digest(), "little")
    return np.random.default_rng([seed, digest])


def make_example(
    asset: Asset, config: ExampleConfig, rng: np.random.Generator, surface: Surface | None = None
) -> Example:
    """The example of one decoded asset; raises TooManyJoints or RigError/ValueError. `surface`
    is the asset's mesh ready for sampling (`Surface.of(asset.vertices, asset.faces)`, made here
    when not given: a cache hands in the one it keeps)."""
    rig = asset.rig
    if rig.num_joints > config.max_joints:
        raise TooManyJoints(f"{rig.num_joints} joints, more than max_joints={config.max_joints}")
    rig.validate(num_vertices=len(asset.vertices))
    order = bfs_order(rig.parents, rng if config.sibling_order == "random" else None)
    rig = rig.reordered(order)
    if asset.feature_size is None:
        feature_size = np.full(rig.num_joints, np.nan, np.float32)
    else:
        feature_size = np.asarray(asset.feature_size, np.float32)[order]
    if surface is None:
        surface = Surface.of(asset.vertices, asset.faces)
    points, normals, skin = surface.sample(rig.weights, config.num_points, rng)
    joints, scale = rig.joints, 1.0
    if config.pose_probability > 0 and rng.random() < config.pose_probability:
        points, normals, joints = pose_augment(points, normals, rig, skin, rng, config.max_angle)
        # Back to the metric frame, measured on the posed samples: posing the whole mesh would
        # give its exact frame but costs V instead of L rows of skinning (see the docs).
        frame = Frame.of(points)
        points, joints, scale = frame.to_unit(points), frame.to_unit(joints), frame.scale
    parents, vertex_skin = rig.parents, rig.weights
    if config.sibling_order == "spatial":
        spatial = bfs_order(parents, key=np.asarray(joints) @ SPATIAL_AXIS)  # spatial[new] = bfs
        joints, parents = joints[spatial], reindex_parents(parents, spatial)
        skin, vertex_skin = skin[:, spatial], vertex_skin[:, spatial]
        feature_size, order = feature_size[spatial], order[spatial]
    return Example(
        key=asset.key,
        points=points,
        normals=normals,
        joints=np.asarray(joints, np.float32),
        parents=parents,
        skin=skin,
        feature_size=(feature_size * scale).astype(np.float32),
        order=order,
        scale=float(scale),
        mesh=(asset.vertices, asset.faces, vertex_skin) if config.keep_mesh else None,
    )


def collate(examples: list[Example], max_joints: int) -> dict:
    """A batch dict per docs/contracts.md: joints padded to `max_joints`, plus `__key__`."""
    size, num_points = len(examples), examples[0].points.shape[0]
    joints = np.zeros((size, max_joints, 3), np.float32)
    parents = np.full((size, max_joints), -1, np.int64)
    skin = np.zeros((size, num_points, max_joints), np.float32)
    feature_size = np.zeros((size, max_joints), np.float32)
    num_joints = np.array([len(example.parents) for example in examples], np.int64)
    for row, example in enumerate(examples):
        k = num_joints[row]
        joints[row, :k] = example.joints
        parents[row, :k] = example.parents
        skin[row, :, :k] = example.skin
        feature_size[row, :k] = example.feature_size
    batch = {
        "points": torch.from_numpy(np.stack([example.points for example in examples])),
        "normals": torch.from_numpy(np.stack([example.normals for example in examples])),
        "joints": torch.from_numpy(joints),
        "parents": torch.from_numpy(parents),
        "num_joints": torch.from_numpy(num_joints),
        "joint_mask": torch.arange(max_joints)[None, :] < torch.from_numpy(num_joints)[:, None],
        "skin": torch.from_numpy(skin),
        "feature_size": torch.from_numpy(feature_size),
        "__key__": [example.key for example in examples],
    }
    if examples[0].mesh is not None:  # lists: meshes differ in size
        for index, name in enumerate(("mesh_vertices", "mesh_faces", "mesh_skin")):
            batch[name] = [torch.from_numpy(np.asarray(example.mesh[index])) for example in examples]
    return batch
