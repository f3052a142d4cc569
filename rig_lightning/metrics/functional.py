"""Rigging metrics for one shape, as RigNet defined them.

The definitions are those of docs/metrics.md, which takes them from the logic of the
evaluation scripts of RigNet's author (``dongyang-mt/RigNet``, commit ``0e89b5a``, folder
``evaluation/``; the same helpers are in ``zhan-xu/MoRig:utils/eval_utils.py``). This module is our
own implementation of that description, not a copy of that (GPL) code.

Conventions shared by every function:

- Inputs are numpy arrays, torch tensors (any device) or nested lists, for one shape.
  Joints are ``[K, 3]``; ``parents[k]`` is the index of joint ``k``'s parent, ``-1`` for a root.
- Distances are in the caller's frame. Measure in the metric frame (longest side of the mesh's
  axis-aligned bounding box is 1), where the bone sampling step of 0.005 is meant.
- A chamfer distance involving a skeleton with no joint is ``nan`` (undefined: docs/metrics.md counts
  such a prediction as invalid and leaves it out of the averages); a ratio ``0 / 0`` is ``0.0``.
"""

from __future__ import annotations

import math

import numpy as np
from apted import APTED, Config
from apted.helpers import Tree
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist

from rig_lightning.metrics._arrays import parents_array, points_array, to_numpy
from rig_lightning.metrics.feature_size import feature_size

__all__ = [
    "BONE_STEP",
    "cd_b2b",
    "cd_j2b",
    "cd_j2j",
    "connectivity_accuracy",
    "feature_size",
    "joint_matching",
    "sample_bone",
    "sample_skeleton",
    "skeleton_scores",
    "skinning_scores",
    "tree_edit_distance",
]

#: Spacing of the points sampled along each bone (docs/metrics.md ``sample_skeleton``), metric frame.
BONE_STEP = 0.005


def _ratio(num: float, den: float) -> float:
    return float(num) / float(den) if den else 0.0


# --- sampling and chamfer helpers ---------------------------------------------------------------


def sample_bone(p, c, step: float = BONE_STEP) -> np.ndarray:
    """Points along the bone from ``p`` to ``c``: ``round(|c - p| / step) + 1`` points, both ends
    included; a zero-length bone gives the single point ``p``."""
    return sample_skeleton(np.stack([points_array(p)[0], points_array(c)[0]]), [-1, 0], step)


def sample_skeleton(joints, parents, step: float = BONE_STEP) -> np.ndarray:
    """Concatenation of :func:`sample_bone` over every bone (joint with a parent), ``[N, 3]``.

    A skeleton without bones (one joint, or only roots) is represented by its joints. Joints that
    belong to no bone in a skeleton that has bones are not sampled (samples come from bones).
    """
    joints = points_array(joints)
    parents = parents_array(parents, len(joints))
    child = np.flatnonzero(parents >= 0)
    if child.size == 0:
        return joints.copy()
    start = joints[parents[child]]
    vec = joints[child] - start
    n = np.rint(np.linalg.norm(vec, axis=1) / step).astype(np.int64)
    counts = n + 1
    bone = np.repeat(np.arange(len(child)), counts)
    k = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    t = k / np.maximum(n, 1)[bone]  # n == 0 gives k == 0: the one point p
    return start[bone] + vec[bone] * t[:, None]


def _oneway(a: np.ndarray, b: np.ndarray) -> float:
    """Mean over ``a`` of the distance to the nearest point of ``b``."""
    if len(a) == 0 or len(b) == 0:
        return math.nan
    return float(cKDTree(b).query(a)[0].mean())


def _chamfer(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric, averaged, Euclidean (not squared) chamfer distance."""
    return 0.5 * (_oneway(a, b) + _oneway(b, a))


def _j2b(pj, ps, gj, gs) -> float:
    return 0.5 * (_oneway(pj, gs) + _oneway(gj, ps))


# --- skeleton metrics ---------------------------------------------------------------------------


def cd_j2j(pj, gj) -> float:
    """CD-J2J: chamfer distance between the predicted and the GT joints."""
    return _chamfer(points_array(pj), points_array(gj))


def cd_j2b(pj, pp, gj, gp) -> float:
    """CD-J2B: ``0.5 * (oneway(J_pred, S_gt) + oneway(J_gt, S_pred))``, ``S`` = bone samples."""
    pj, gj = points_array(pj), points_array(gj)
    return _j2b(pj, sample_skeleton(pj, pp), gj, sample_skeleton(gj, gp))


def cd_b2b(pj, pp, gj, gp) -> float:
    """CD-B2B: chamfer distance between the bone samples of the two skeletons."""
    return _chamfer(sample_skeleton(pj, pp), sample_skeleton(gj, gp))


def random_surface_joints(points, count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` distinct rows of the shape's points (N, 3) drawn at random: the joints of a model
    that learned nothing, the floor the joint metrics of a trained model must beat."""
    points = points_array(points)
    return points[rng.choice(len(points), size=count, replace=False)]


def joint_matching(pj, gj, tolerance) -> dict[str, float]:
    """Joint IoU, precision and recall under a one-to-one (Hungarian) matching.

    ``D[g, p] = |J_gt[g] - J_pred[p]|`` is matched with ``scipy.optimize.linear_sum_assignment``
    (``min(G, P)`` pairs); a pair is a true positive when ``D[g, p] < tolerance[g]`` (the feature
    size of GT joint ``g``). ``iou = 2 TP / (P + G)`` (RigNet's name for this Dice form),
    ``precision = TP / P``, ``recall = TP / G``.
    """
    pj, gj = points_array(pj), points_array(gj)
    tol = to_numpy(tolerance).astype(np.float64).reshape(-1)
    if len(tol) != len(gj):
        raise ValueError(f"{len(tol)} tolerances for {len(gj)} GT joints")
    if not np.isfinite(tol).all():  # NaN compares false: every joint would silently miss
        raise ValueError(
            "the GT joints' feature sizes (the match tolerances) are missing or not finite: "
            "the shards store none (meta.json `feature_size`); rig-data synth and convert "
            "measure them"
        )
    tp = 0
    if len(pj) and len(gj):
        dist = cdist(gj, pj)
        rows, cols = linear_sum_assignment(dist)
        tp = int((dist[rows, cols] < tol[rows]).sum())
    num_p, num_g = len(pj), len(gj)
    return {
        "iou": _ratio(2 * tp, num_p + num_g),
        "precision": _ratio(tp, num_p),
        "recall": _ratio(tp, num_g),
    }


def skeleton_scores(pj, pp, gj, gp, tolerance) -> dict[str, float]:
    """Every skeleton metric of one shape at once (bone samples computed once): ``iou``,
    ``precision``, ``recall``, ``cd_j2j``, ``cd_j2b``, ``cd_b2b``, ``edit_distance``."""
    pj, gj = points_array(pj), points_array(gj)
    ps, gs = sample_skeleton(pj, pp), sample_skeleton(gj, gp)
    return {
        **joint_matching(pj, gj, tolerance),
        "cd_j2j": _chamfer(pj, gj),
        "cd_j2b": _j2b(pj, ps, gj, gs),
        "cd_b2b": _chamfer(ps, gs),
        "edit_distance": tree_edit_distance(pp, gp),
    }


# --- connectivity metrics -----------------------------------------------------------------------


def _edge_keys(parents: np.ndarray) -> np.ndarray:
    """Undirected parent-child edges, each encoded as one integer ``min * K + max``."""
    child = np.flatnonzero(parents >= 0)
    lo = np.minimum(child, parents[child])
    hi = np.maximum(child, parents[child])
    return np.unique(lo * len(parents) + hi)


def connectivity_accuracy(pp, gp) -> float:
    """``|E_gt ∩ E_pred| / |E_pred|`` over undirected parent-child edges, both trees on the same
    (GT) joints. A prediction with no edge scores 1.0 if the GT has none either, else 0.0."""
    gp = parents_array(gp)
    pp = parents_array(pp, len(gp))
    pred, gt = _edge_keys(pp), _edge_keys(gp)
    if len(pred) == 0:
        return float(len(gt) == 0)
    return len(np.intersect1d(pred, gt, assume_unique=True)) / len(pred)


class _ShapeOnly(Config):
    """Unit-cost insert and delete, free rename: only the shapes of the trees are compared."""

    def rename(self, node1, node2):
        return 0


def _ordered_tree(parents) -> Tree:
    """The skeleton as an ordered ``apted`` tree under a virtual root.

    Children are ordered by joint index. Every root of the skeleton hangs from one virtual root,
    so forests (several roots) and empty skeletons are handled; with free renames the two virtual
    roots always match each other at no cost, so for single-root skeletons the distance is the
    plain tree edit distance.
    """
    parents = parents_array(parents)
    virtual = Tree("root")
    nodes = [Tree(str(k)) for k in range(len(parents))]
    for k, p in enumerate(parents):  # ascending k: children lists come out ordered by index
        (virtual if p < 0 else nodes[p]).children.append(nodes[k])
    reached, stack = 0, list(virtual.children)
    while stack:  # a cycle would never hang from the virtual root
        node = stack.pop()
        reached += 1
        stack.extend(node.children)
    if reached != len(parents):
        raise ValueError("parents contain a cycle; a skeleton must be a forest")
    return virtual


def tree_edit_distance(pp, gp) -> int:
    """Tree edit distance (``apted``) between the predicted and the GT skeleton trees.

    Unit-cost insert and delete, zero rename cost, ordered trees with children ordered by joint
    index; several roots are joined under a virtual root (see :func:`_ordered_tree`). A
    prediction with no joint is at distance ``G`` (every GT joint inserted). ``apted`` recurses
    over tree depth: chains deeper than about 1,000 joints exceed Python's recursion limit.
    """
    return int(APTED(_ordered_tree(pp), _ordered_tree(gp), _ShapeOnly()).compute_edit_distance())


# --- skinning metrics ---------------------------------------------------------------------------


def _sparsify(weights: np.ndarray, rel_threshold: float) -> np.ndarray:
    """Zero every weight below ``rel_threshold`` times its row's maximum, renormalise rows."""
    kept = np.where(weights < rel_threshold * weights.max(axis=1, keepdims=True), 0.0, weights)
    total = kept.sum(axis=1, keepdims=True)
    return np.divide(kept, total, out=np.zeros_like(kept), where=total > 0)


def skinning_scores(pred_w, gt_w, rel_threshold: float = 0.5) -> dict[str, float]:
    """Skinning precision, recall, average and maximum L1 of one shape, ``[V, K]`` weights.

    Only vertices whose GT weights sum to 1 within 0.01 are scored. The prediction is sparsified
    first (a softmax never outputs exact zeros): weights below ``rel_threshold * row max`` are
    zeroed (RigNet used 0.5) and rows renormalised. Over all scored (vertex, joint) pairs,
    ``precision = #(pred > 0 and gt > 0) / #(pred > 0)``, ``recall = ... / #(gt > 0)``;
    ``avg_l1`` is the mean and ``max_l1`` the maximum over vertices of ``sum_j |pred - gt|``.
    All four are ``nan`` when no vertex has valid GT weights.
    """
    pred = to_numpy(pred_w).astype(np.float64)
    gt = to_numpy(gt_w).astype(np.float64)
    if pred.ndim != 2 or pred.shape != gt.shape:
        raise ValueError(f"weights must both be [V, K], got {pred.shape} and {gt.shape}")
    valid = np.abs(gt.sum(axis=1) - 1.0) <= 0.01
    if not valid.any():
        return dict.fromkeys(("precision", "recall", "avg_l1", "max_l1"), math.nan)
    pred, gt = _sparsify(pred[valid], rel_threshold), gt[valid]
    pos_pred, pos_gt = pred > 0, gt > 0
    both = np.count_nonzero(pos_pred & pos_gt)
    l1 = np.abs(pred - gt).sum(axis=1)
    return {
        "precision": _ratio(both, np.count_nonzero(pos_pred)),
        "recall": _ratio(both, np.count_nonzero(pos_gt)),
        "avg_l1": float(l1.mean()),
        "max_l1": float(l1.max()),
    }
