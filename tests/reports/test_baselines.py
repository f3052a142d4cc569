"""reports/baselines.py, bone_heat.py and categories.py: the baselines and the pooled rows, on
hand-checkable cases."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from rig_lightning.metrics import functional as F
from tests.reports.report_data import BAR_JOINTS, BAR_PARENTS, bar_asset, by_nearest_bone_by_hand
from tests.scripts import script_module

baselines = script_module("reports", "baselines")
bone_heat = script_module("reports", "bone_heat")
categories = script_module("reports", "categories")


def test_nearest_bone_gives_each_vertex_the_joint_of_its_nearest_bone():
    x = np.array([-0.75, -0.25, 0.25, 0.75, 1.2])  # the last past the tip: the leaf joint's
    vertices = np.stack([x, np.full(5, 0.1), np.zeros(5)], axis=1)
    weights = baselines.nearest_bone_weights(vertices, BAR_JOINTS, BAR_PARENTS)
    np.testing.assert_array_equal(weights.argmax(1), [0, 0, 1, 1, 2])
    assert F.skinning_scores(weights, by_nearest_bone_by_hand(x))["avg_l1"] == 0.0
    blended = by_nearest_bone_by_hand(x)
    blended[0] = [0.5, 0.5, 0.0]  # one vertex of five shared: L1 |1 - 0.5| + |0 - 0.5| = 1 there
    assert F.skinning_scores(weights, blended)["avg_l1"] == pytest.approx(1 / 5)


def test_nearest_bone_scores_zero_on_a_bar_whose_ground_truth_is_its_own_rule():
    asset = bar_asset("bar", "articulated")
    weights = baselines.nearest_bone_weights(asset.vertices, BAR_JOINTS, BAR_PARENTS)
    assert F.skinning_scores(weights, asset.rig.weights)["avg_l1"] == 0.0


def test_a_random_tree_has_its_root_first_and_every_parent_before_its_child():
    rng = np.random.default_rng(0)
    trees = [baselines.random_tree_parents(6, rng) for _ in range(300)]
    for parents in trees:
        assert parents[0] == -1 and all(0 <= parents[k] < k for k in range(1, 6))
    # joint 3's parent is drawn uniformly from joints 0, 1, 2
    counts = np.bincount([parents[3] for parents in trees], minlength=3)
    assert counts.min() > 70


def test_the_spanning_tree_joins_joints_by_least_length_from_the_root():
    joints = np.array([[0.0, 0, 0], [1, 0, 0], [3, 0, 0], [1, 2.5, 0]])
    np.testing.assert_array_equal(baselines.spanning_tree_parents(joints, root=2), [1, 2, -1, 1])


def test_a_leaf_bone_extends_past_its_joint_along_its_parents_bone():
    segments = bone_heat.bone_segments(BAR_JOINTS, BAR_PARENTS)
    owners = [owner for owner, _, _ in segments]
    assert owners == [0, 1, 2]
    np.testing.assert_allclose(segments[2][2], [1.5, 0, 0])  # tip + half of the bone 0 -> 1
    (only,) = bone_heat.bone_segments(np.zeros((1, 3)), np.array([-1]))
    assert only[0] == 0 and np.linalg.norm(only[2] - only[1]) > 0  # a lone root still gets a bone


def test_weld_merges_coincident_vertices_and_drops_the_faces_that_collapse():
    vertices = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 0, 0], [1, 1, 0], [0, 0, 1e-9]])
    faces = np.array([[0, 1, 2], [3, 4, 2], [0, 5, 1]])  # the last collapses: 5 is 0
    welded, welded_faces, inverse = bone_heat.weld(vertices, faces)
    assert len(welded) == 4
    np.testing.assert_array_equal(welded[inverse], np.round(vertices, 6))
    assert inverse[1] == inverse[3] and inverse[0] == inverse[5]
    assert len(welded_faces) == 2 and (welded_faces[0] == inverse[[0, 1, 2]]).all()


def test_pooled_rows_weight_each_category_by_the_shapes_each_metric_averages():
    rows = [
        {"iou": 0.5, "connectivity_accuracy": 1.0, "skin_avg_l1": 0.2, "num_shapes": 2.0, "num_invalid": 0.0},
        {
            "iou": 1.0,
            "connectivity_accuracy": 0.0,
            "skin_avg_l1": None,
            "num_shapes": 3.0,
            "num_invalid": 2.0,
        },
    ]
    all_shapes = categories.pooled(rows, skin_shapes=[2, 0])
    assert all_shapes["iou"] == pytest.approx((0.5 * 2 + 1.0 * 1) / 3)  # valid shapes only: 2 and 1
    assert all_shapes["connectivity_accuracy"] == pytest.approx(2 / 5)
    assert all_shapes["skin_avg_l1"] == pytest.approx(0.2)
    assert all_shapes["num_shapes"] == 5 and all_shapes["num_invalid"] == 2


def test_split_by_category_copies_each_sample_into_its_categorys_shard(tmp_path):
    from webdataset.tariterators import tarfile_samples

    from tests.reports.report_data import write_bars

    source = write_bars(tmp_path / "set", {"humanoid": 2, "serpent": 3}, package="pkg")
    broken = tmp_path / "set" / "test-000001.tar"
    broken.write_bytes(b"not a tar")
    urls = [str(source / "test-000000.tar"), str(broken)]
    split = categories.split_by_category(urls, tmp_path / "out", limit=2)
    assert {name: e["shapes"] for name, e in split["categories"].items()} == {"humanoid": 2, "serpent": 2}
    assert split["categories"]["serpent"]["skin_shapes"] == 2
    assert split["categories"]["humanoid"]["packages"] == {"pkg": 2}
    assert len(split["unreadable"]) == 1 and "test-000001.tar" in split["unreadable"][0]
    keys = [s["__key__"] for s in tarfile_samples([{"url": split["categories"]["serpent"]["shards"]}])]
    assert keys == ["serpent_0", "serpent_1"]


@pytest.mark.blender
def test_bone_heat_weights_the_bar_by_its_bones_and_goes_on_past_a_broken_skeleton():
    asset = bar_asset("bar", "articulated")
    python = sys.executable if _has_bpy() else pytest.skip("needs bpy (the [blender] extra)")
    broken = np.array([-1, 0, 5])  # a parent that is no joint
    failed, (weights, unweighted) = bone_heat.bone_heat_weights(
        [
            (asset.vertices, asset.faces, BAR_JOINTS, broken),
            (asset.vertices, asset.faces, BAR_JOINTS, BAR_PARENTS),
        ],
        python,
    )
    assert isinstance(failed, str) and failed.startswith("bone heat:")
    assert weights.shape == (len(asset.vertices), 3) and unweighted == 0
    np.testing.assert_allclose(weights.sum(1), 1, atol=1e-5)
    x = asset.vertices[:, 0]
    assert (weights[x < -0.5].argmax(1) == 0).all() and (weights[(x > 0.2) & (x < 0.8)].argmax(1) == 1).all()


def _has_bpy() -> bool:
    import importlib.util

    return importlib.util.find_spec("bpy") is not None
