"""The rig data model: a skeleton tree with skin weights, and what is done to it.

A rig is K joints (positions in the bind pose), a parent index per joint (-1 for the root),
joint names, and optionally a dense [V, K] skin-weight matrix over the V vertices of its mesh.
Everything here is numpy; the data pipeline converts to tensors at the very end.

The functions below are the one place in the project for: validation, BFS serialisation with
a random order among siblings, forward kinematics and linear blend skinning, the paper's random
pose augmentation, and the coordinate frame of docs/metrics.md.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np

MAX_JOINTS = 64  # the paper's limit on joints per training asset
WEIGHT_SUM_TOLERANCE = 1e-3


class RigError(ValueError):
    """A rig that breaks one of the rules of `Rig.validate`; the message says which."""


# ---------------------------------------------------------------------------------------------
# Trees


def children_of(parents: np.ndarray) -> list[list[int]]:
    """Children of every joint, each list in increasing joint index."""
    children: list[list[int]] = [[] for _ in range(len(parents))]
    for joint, parent in enumerate(parents):
        if parent >= 0:
            children[int(parent)].append(joint)
    return children


def check_tree(parents: np.ndarray) -> int:
    """Check that `parents` describes one tree and return its root; raise RigError if not."""
    parents = np.asarray(parents)
    num_joints = len(parents)
    if num_joints == 0:
        raise RigError("the skeleton has no joints")
    bad = np.flatnonzero((parents < -1) | (parents >= num_joints))
    if len(bad):
        raise RigError(f"joint {bad[0]} has parent {parents[bad[0]]}, outside 0..{num_joints - 1}")
    roots = np.flatnonzero(parents == -1)
    if len(roots) != 1:
        raise RigError(f"the skeleton must have exactly one root, found {len(roots)}")
    # Every joint must reach the root; a joint that does not sits on a cycle or below one.
    reached = np.zeros(num_joints, dtype=bool)
    reached[roots[0]] = True
    for joint in bfs_order(parents):
        reached[joint] = True
    if not reached.all():
        joint = int(np.flatnonzero(~reached)[0])
        raise RigError(f"joint {joint} is on a cycle: following its parents never reaches the root")
    return int(roots[0])


def bfs_order(
    parents: np.ndarray, rng: np.random.Generator | None = None, key: np.ndarray | None = None
) -> np.ndarray:
    """Breadth-first order of the joints, starting at the root.

    Siblings are visited in increasing index by default; in a random order drawn from `rng` when
    it is given (the paper's random sibling order); in increasing `key` (one value per joint,
    ties by index) when that is given. Returns `order` with `order[new] = old`; joints
    unreachable from the root (cycles) are left out.
    """
    children = children_of(parents)
    roots = [j for j, p in enumerate(parents) if p < 0]
    order: list[int] = []
    queue = deque(roots[:1])
    while queue:
        joint = queue.popleft()
        order.append(joint)
        kids = children[joint]
        if rng is not None and len(kids) > 1:
            kids = [kids[i] for i in rng.permutation(len(kids))]
        elif key is not None:
            kids = sorted(kids, key=lambda kid: key[kid])
        queue.extend(kids)
    return np.asarray(order, dtype=np.int64)


def reindex_parents(parents: np.ndarray, order: np.ndarray) -> np.ndarray:
    """Parents after reordering the joints by `order` (`order[new] = old`)."""
    new_index = np.empty(len(parents), dtype=np.int64)
    new_index[order] = np.arange(len(order))
    old_parents = np.asarray(parents)[order]
    return np.where(old_parents < 0, -1, new_index[np.maximum(old_parents, 0)])


# ---------------------------------------------------------------------------------------------
# The rig


@dataclass
class Rig:
    """A skeleton with optional skin weights. `parents[k] = -1` marks the root."""

    joints: np.ndarray  # (K, 3) float32, bind pose
    parents: np.ndarray  # (K,) int64
    names: list[str] = field(default_factory=list)
    weights: np.ndarray | None = None  # (V, K) float32, rows sum to 1

    def __post_init__(self) -> None:
        self.joints = np.asarray(self.joints, dtype=np.float32).reshape(-1, 3)
        self.parents = np.asarray(self.parents, dtype=np.int64).reshape(-1)
        if not self.names:
            self.names = [f"joint_{k}" for k in range(len(self.parents))]
        if self.weights is not None:
            self.weights = np.asarray(self.weights, dtype=np.float32)

    @property
    def num_joints(self) -> int:
        return len(self.parents)

    def validate(self, num_vertices: int | None = None, max_joints: int | None = None) -> Rig:
        """Raise RigError naming the first broken rule; return self when all hold.

        Rules: one tree (one root, no cycles), at most `max_joints` joints, finite joints, one
        name per joint, and skin weights (when present) of shape [num_vertices, K], finite,
        non-negative, with every row summing to 1.
        """
        k = self.num_joints
        if len(self.joints) != k:
            raise RigError(f"{len(self.joints)} joint positions but {k} parent indices")
        if len(self.names) != k:
            raise RigError(f"{len(self.names)} joint names but {k} joints")
        check_tree(self.parents)
        if max_joints is not None and k > max_joints:
            raise RigError(f"{k} joints, more than the limit of {max_joints}")
        if not np.isfinite(self.joints).all():
            raise RigError(f"joint {np.flatnonzero(~np.isfinite(self.joints).all(1))[0]} is not finite")
        if self.weights is not None:
            self._validate_weights(num_vertices)
        return self

    def _validate_weights(self, num_vertices: int | None) -> None:
        weights = self.weights
        if weights.ndim != 2 or weights.shape[1] != self.num_joints:
            raise RigError(f"skin weights have shape {weights.shape}, expected [V, {self.num_joints}]")
        if num_vertices is not None and weights.shape[0] != num_vertices:
            raise RigError(f"skin weights cover {weights.shape[0]} vertices, the mesh has {num_vertices}")
        if not np.isfinite(weights).all():
            raise RigError("skin weights contain NaN or infinity")
        if (weights < 0).any():
            vertex = int(np.flatnonzero((weights < 0).any(1))[0])
            raise RigError(f"skin weights of vertex {vertex} are negative")
        sums = weights.sum(1)
        off = np.flatnonzero(np.abs(sums - 1) > WEIGHT_SUM_TOLERANCE)
        if len(off):
            raise RigError(f"skin weights of vertex {off[0]} sum to {sums[off[0]]:.4f}, not 1")

    def reordered(self, order: np.ndarray) -> Rig:
        """The same rig with its joints in `order` (`order[new] = old`)."""
        return replace(
            self,
            joints=self.joints[order],
            parents=reindex_parents(self.parents, order),
            names=[self.names[i] for i in order],
            weights=None if self.weights is None else self.weights[:, order],
        )

    def bfs(self, rng: np.random.Generator | None = None) -> Rig:
        """BFS serialisation: root first, each parent before its children (random sibling order
        when `rng` is given)."""
        return self.reordered(bfs_order(self.parents, rng))


# ---------------------------------------------------------------------------------------------
# Kinematics


def axis_angle_matrices(axes: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """Rotation matrices (N, 3, 3) for unit `axes` (N, 3) and `angles` (N,) in radians."""
    x, y, z = axes[:, 0], axes[:, 1], axes[:, 2]
    zero = np.zeros_like(x)
    cross = np.stack([zero, -z, y, z, zero, -x, -y, x, zero], 1).reshape(-1, 3, 3)
    sin, cos = np.sin(angles)[:, None, None], np.cos(angles)[:, None, None]
    # Rodrigues: R = I + sin K + (1 - cos) K^2
    return np.eye(3)[None] + sin * cross + (1 - cos) * (cross @ cross)


def forward_kinematics(joints: np.ndarray, parents: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """Global transforms (K, 4, 4) that take bind-pose points to the posed frame.

    Joint k rotates by `rotations[k]` (3x3) about its own bind position; the rotation is applied
    down the tree, so a child follows every rotation of its ancestors.
    Requires parent index < child index (a BFS-ordered rig).
    """
    joints = np.asarray(joints, dtype=np.float64)
    num_joints = len(joints)
    local = np.tile(np.eye(4), (num_joints, 1, 1))
    local[:, :3, :3] = rotations
    # T(j) R T(-j): rotate about the joint's own position
    local[:, :3, 3] = joints - np.einsum("kab,kb->ka", rotations, joints)
    transforms = np.empty_like(local)
    for k in range(num_joints):
        parent = parents[k]
        if parent >= k:
            raise RigError("forward_kinematics needs parents before children (BFS order)")
        transforms[k] = local[k] if parent < 0 else transforms[parent] @ local[k]
    return transforms


def linear_blend_skinning(points: np.ndarray, weights: np.ndarray, transforms: np.ndarray) -> np.ndarray:
    """Deform points (N, 3) with skin weights (N, K) and global transforms (K, 4, 4)."""
    blended = np.einsum("nk,kab->nab", weights, transforms)  # (N, 4, 4)
    return np.einsum("nab,nb->na", blended[:, :3, :3], points) + blended[:, :3, 3]


def posed_joints(joints: np.ndarray, transforms: np.ndarray) -> np.ndarray:
    """Joint positions after posing: each joint moves with its own transform."""
    return np.einsum("kab,kb->ka", transforms[:, :3, :3], joints) + transforms[:, :3, 3]


def random_rotations(num_joints: int, max_angle_deg: float, rng: np.random.Generator) -> np.ndarray:
    """One rotation per joint about a uniformly random axis by an angle uniform in
    [-max_angle, max_angle]. The root gets the identity: turning it only turns the whole asset."""
    axes = rng.normal(size=(num_joints, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.deg2rad(rng.uniform(-max_angle_deg, max_angle_deg, size=num_joints))
    angles[0] = 0.0
    return axis_angle_matrices(axes, angles)


def pose_augment(
    points: np.ndarray,
    normals: np.ndarray,
    rig: Rig,
    point_weights: np.ndarray,
    rng: np.random.Generator,
    max_angle_deg: float = 45.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The paper's online pose augmentation: a random rotation per joint applied down the tree.

    `rig` must be BFS-ordered; `point_weights` (N, K) are the GT weights of `points`. Points are
    deformed by linear blend skinning, normals by the blended rotation (renormalised), joints by
    their own transforms, so bone lengths are kept. Returns (points, normals, joints) as float32.
    """
    rotations = random_rotations(rig.num_joints, max_angle_deg, rng)
    transforms = forward_kinematics(rig.joints, rig.parents, rotations)
    new_points = linear_blend_skinning(points, point_weights, transforms)
    blended = np.einsum("nk,kab->nab", point_weights, transforms[:, :3, :3])
    new_normals = np.einsum("nab,nb->na", blended, normals)
    new_normals /= np.maximum(np.linalg.norm(new_normals, axis=1, keepdims=True), 1e-12)
    new_joints = posed_joints(rig.joints, transforms)
    return new_points.astype(np.float32), new_normals.astype(np.float32), new_joints.astype(np.float32)


# ---------------------------------------------------------------------------------------------
# Frames


@dataclass(frozen=True)
class Frame:
    """The metric frame of docs/metrics.md (also the model's input frame).

    `to_unit` moves the centre of the bounding box of the reference vertices to the origin and
    scales its longest side to 1; `from_unit` undoes it (back to the asset's own units).
    """

    center: np.ndarray  # (3,)
    scale: float  # multiply centred coordinates by this

    @classmethod
    def of(cls, vertices: np.ndarray) -> Frame:
        vertices = np.asarray(vertices, dtype=np.float64)
        low, high = vertices.min(0), vertices.max(0)
        extent = float((high - low).max())
        if not np.isfinite(extent) or extent <= 0:
            raise RigError("the mesh has no extent: all its vertices coincide")
        return cls(center=(low + high) / 2, scale=1.0 / extent)

    def to_unit(self, x: np.ndarray) -> np.ndarray:
        return ((np.asarray(x, dtype=np.float64) - self.center) * self.scale).astype(np.float32)

    def from_unit(self, x: np.ndarray) -> np.ndarray:
        return (np.asarray(x, dtype=np.float64) / self.scale + self.center).astype(np.float32)
