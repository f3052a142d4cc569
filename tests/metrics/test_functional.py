"""Hand-computed cases for every per-shape metric in rig_lightning.metrics.functional."""

import math

import numpy as np
import pytest
import torch
from scipy.spatial.distance import cdist

from rig_lightning.metrics import functional as F

from .skeletons import T_JOINTS, T_PARENTS

TOL = np.full(4, 0.05)


def all_skeleton_scores(pj, pp, gj=T_JOINTS, gp=T_PARENTS, tol=TOL):
    """skeleton_scores, checked against the single-metric functions it combines."""
    scores = F.skeleton_scores(pj, pp, gj, gp, tol)
    single = {
        **F.joint_matching(pj, gj, tol),
        "cd_j2j": F.cd_j2j(pj, gj),
        "cd_j2b": F.cd_j2b(pj, pp, gj, gp),
        "cd_b2b": F.cd_b2b(pj, pp, gj, gp),
        "edit_distance": F.tree_edit_distance(pp, gp),
    }
    assert scores.keys() == single.keys()
    for key in scores:
        assert scores[key] == pytest.approx(single[key], nan_ok=True), key
    return scores


def test_sample_bone_counts_and_endpoints():
    points = F.sample_bone([0, 0, 0], [0, 0.1, 0])
    assert len(points) == 21
    np.testing.assert_allclose(points[[0, -1]], [[0, 0, 0], [0, 0.1, 0]])
    np.testing.assert_allclose(np.diff(points[:, 1]), 0.005)
    assert len(F.sample_bone([0, 0, 0], [0.0126, 0, 0])) == 4  # round(2.52) = 3 steps
    np.testing.assert_array_equal(F.sample_bone([1, 2, 3], [1, 2, 3]), [[1, 2, 3]])  # zero length


def test_sample_skeleton_edge_cases():
    assert F.sample_skeleton(T_JOINTS, T_PARENTS).shape == (63, 3)
    np.testing.assert_array_equal(F.sample_skeleton([[1, 2, 3]], [-1]), [[1, 2, 3]])  # one joint
    assert F.sample_skeleton(np.zeros((0, 3)), np.zeros(0)).shape == (0, 3)
    # a duplicated joint adds a zero-length bone: one more point, the same point set
    assert len(F.sample_skeleton(np.vstack([T_JOINTS, T_JOINTS[3]]), np.append(T_PARENTS, 3))) == 64
    dup_joints, dup_parents = np.vstack([T_JOINTS, T_JOINTS[3]]), np.append(T_PARENTS, 3)
    assert F.cd_b2b(dup_joints, dup_parents, T_JOINTS, T_PARENTS) == 0


def test_identical_skeletons():
    scores = all_skeleton_scores(T_JOINTS, T_PARENTS)
    assert scores == {
        "iou": 1,
        "precision": 1,
        "recall": 1,
        "cd_j2j": 0,
        "cd_j2b": 0,
        "cd_b2b": 0,
        "edit_distance": 0,
    }
    assert F.connectivity_accuracy(T_PARENTS, T_PARENTS) == 1


def test_translated_skeleton():
    # Shifted off the skeleton's plane: every point's nearest neighbour is its own copy, so all
    # three distances equal the shift; joints match within 0.05 but not within 0.005.
    shifted = T_JOINTS + [0.0, 0.0, 0.01]
    gt_joints, gt_parents = torch.tensor(T_JOINTS), torch.tensor(T_PARENTS)  # tensors work too
    scores = all_skeleton_scores(shifted, T_PARENTS, gt_joints, gt_parents)
    for key in ("cd_j2j", "cd_j2b", "cd_b2b"):
        assert scores[key] == pytest.approx(0.01)
    assert scores["iou"] == 1 and scores["edit_distance"] == 0
    none = {"iou": 0, "precision": 0, "recall": 0}
    assert F.joint_matching(shifted, T_JOINTS, np.full(4, 0.005)) == none


def test_missing_feature_sizes_are_an_error_not_a_silent_miss():
    # a shard without feature sizes gives NaN tolerances, against which every distance is "not <"
    tolerance = np.array([0.05, np.nan, 0.05, 0.05])
    with pytest.raises(ValueError, match="feature sizes"):
        F.joint_matching(T_JOINTS, T_JOINTS, tolerance)


def test_one_missing_joint():
    # The arm joint (0.1, 0.1, 0) is missing; its nearest predicted joint / bone point is 0.1 away.
    scores = all_skeleton_scores(T_JOINTS[:3], T_PARENTS[:3])
    assert scores["iou"] == pytest.approx(6 / 7)
    assert scores["precision"] == 1 and scores["recall"] == 0.75
    assert scores["cd_j2j"] == pytest.approx(0.5 * 0.1 / 4)
    assert scores["cd_j2b"] == pytest.approx(0.5 * 0.1 / 4)
    # the 21 GT arm samples lie 0.005 k (k = 0..20) from the spine's samples: sum 1.05 over 63
    assert scores["cd_b2b"] == pytest.approx(0.5 * 1.05 / 63)
    assert scores["edit_distance"] == 1


def test_single_joint_prediction():
    # One joint at the middle joint: it is its own bone sample. Each 21-sample bone of the GT
    # is 0.005 k (k = 0..20) from it, a sum of 1.05 per bone, 3.15 over the 63 samples.
    scores = all_skeleton_scores([[0.0, 0.1, 0.0]], [-1])
    assert scores["iou"] == pytest.approx(2 / 5)
    assert scores["precision"] == 1 and scores["recall"] == 0.25
    assert scores["cd_j2j"] == pytest.approx(0.5 * (0 + 0.3 / 4))
    assert scores["cd_b2b"] == pytest.approx(0.5 * 3.15 / 63)
    assert scores["cd_j2b"] == pytest.approx(0.5 * (0 + 0.3 / 4))
    assert scores["edit_distance"] == 3
    one = all_skeleton_scores([[0.0, 0.1, 0.0]], [-1], [[0.0, 0.1, 0.0]], [-1], [0.01])
    assert one["iou"] == 1 and one["cd_b2b"] == 0 and one["edit_distance"] == 0


def test_prediction_without_joints():
    scores = all_skeleton_scores(np.zeros((0, 3)), np.zeros(0, dtype=int))
    assert [scores[k] for k in ("iou", "precision", "recall")] == [0, 0, 0]
    for key in ("cd_j2j", "cd_j2b", "cd_b2b"):
        assert math.isnan(scores[key])
    assert scores["edit_distance"] == 4  # insert every GT joint


def test_hungarian_beats_greedy():
    # Each GT joint's nearest prediction is p0, but the only assignment with both pairs under the
    # tolerance 0.6 is g0-p1 (0.5), g1-p0 (0.55). Greedy matching takes g0-p0 (0.45) first.
    gt = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    pred = np.array([[0.45, 0, 0], [-0.5, 0, 0]])
    tol = np.array([0.6, 0.6])

    def greedy_tp():
        dist, tp = cdist(gt, pred), 0
        for _ in range(len(gt)):  # closest remaining pair first
            g, p = np.unravel_index(np.argmin(dist), dist.shape)
            tp += dist[g, p] < tol[g]
            dist[g, :] = dist[:, p] = np.inf
        return tp

    assert greedy_tp() == 1
    assert F.joint_matching(pred, gt, tol) == {"iou": 1, "precision": 1, "recall": 1}


def test_joint_matching_tolerance_is_per_gt_joint_and_strict():
    gt = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    pred = gt + [0.1, 0, 0]
    assert F.joint_matching(pred, gt, [0.2, 0.05])["recall"] == 0.5
    assert F.joint_matching(pred, gt, [0.1 + 1e-12, 0.1 - 1e-12])["recall"] == 0.5


@pytest.mark.parametrize(
    ("pred", "gt", "distance"),
    [
        ([-1, 0, 1], [-1, 0, 1], 0),
        ([-1, 0, 1], [-1, 0, 0], 2),  # chain a(b(c)) vs star a(b, c): move c
        ([-1, 0, 1, 2], [-1, 0, 0, 0], 4),  # chains keep 2 of 4 nodes in a star of 4
        ([-1, 0, 0, 1], [-1, 0, 0], 1),  # one extra leaf
        ([-1, 0, 0, 2], [-1, 0, 0, 1], 2),  # r(x, z(y)) vs r(x(y), z): ordered, not 0
        ([-1, -1], [-1, 0], 2),  # two roots (a forest) vs a(b)
        ([], [-1, 0, 0], 3),  # empty prediction: insert everything
    ],
)
def test_tree_edit_distance_known_trees(pred, gt, distance):
    assert F.tree_edit_distance(np.array(pred, dtype=int), np.array(gt, dtype=int)) == distance
    assert F.tree_edit_distance(np.array(gt, dtype=int), np.array(pred, dtype=int)) == distance


def test_tree_edit_distance_rejects_cycles():
    with pytest.raises(ValueError, match="cycle"):
        F.tree_edit_distance([-1, 2, 1], [-1, 0, 0])


def test_connectivity_accuracy():
    assert F.connectivity_accuracy([-1, 0, 1, 2], T_PARENTS) == pytest.approx(2 / 3)  # 2 of 3 edges
    assert F.connectivity_accuracy([1, -1, 1, 1], T_PARENTS) == 1  # edges are undirected
    assert F.connectivity_accuracy([-1, -1, -1, -1], T_PARENTS) == 0  # no predicted edge
    assert F.connectivity_accuracy([-1], [-1]) == 1
    with pytest.raises(ValueError):
        F.connectivity_accuracy([-1, 0], T_PARENTS)


def test_skinning_scores_by_hand():
    pred = np.array(
        [
            [0.70, 0.20, 0.10],  # sparsified to [1, 0, 0]
            [0.45, 0.45, 0.10],  # -> [0.5, 0.5, 0]
            [0.10, 0.20, 0.70],  # -> [0, 0, 1]
            [1.00, 0.00, 0.00],  # GT row sums to 0.8: not scored
        ]
    )
    gt = np.array([[0.9, 0.1, 0.0], [0.0, 1.0, 0.0], [0.2, 0.3, 0.5], [0.5, 0.3, 0.0]])
    # pred > 0: 1 + 2 + 1 = 4, gt > 0: 2 + 1 + 3 = 6, both: 1 + 1 + 1 = 3; L1: 0.2, 1.0, 1.0
    scores = F.skinning_scores(torch.tensor(pred), torch.tensor(gt))
    expected = {"precision": 0.75, "recall": 0.5, "avg_l1": 2.2 / 3, "max_l1": 1.0}
    assert scores == pytest.approx(expected)
    # without the sparsifier every predicted weight is positive: 9 pairs, the 6 GT ones all hit
    dense = F.skinning_scores(pred, gt, rel_threshold=0.0)
    assert dense["precision"] == pytest.approx(6 / 9) and dense["recall"] == 1
    assert dense["avg_l1"] == pytest.approx((0.4 + 1.1 + 0.4) / 3)


def test_skinning_scores_without_valid_vertex():
    scores = F.skinning_scores(np.ones((2, 2)) / 2, np.full((2, 2), 0.2))
    assert all(math.isnan(v) for v in scores.values())


def test_random_surface_joints_are_distinct_points_of_the_shape():
    points = np.arange(30, dtype=np.float32).reshape(10, 3)  # row i = (3i, 3i + 1, 3i + 2)
    chosen = F.random_surface_joints(torch.from_numpy(points), 10, np.random.default_rng(0))
    # all ten rows, each once, in a shuffled order
    np.testing.assert_array_equal(np.sort(chosen[:, 0]), points[:, 0])
    assert not np.array_equal(chosen, points)
    again = F.random_surface_joints(points, 4, np.random.default_rng(0))
    same_seed = F.random_surface_joints(points, 4, np.random.default_rng(0))
    assert again.shape == (4, 3) and np.array_equal(again, same_seed)
    assert len({tuple(row) for row in again}) == 4
