"""Asset -> example -> batch (rig_lightning/data/examples.py), with the rig helpers it uses."""

import numpy as np
import pytest
import torch

from rig_lightning.data.examples import (
    SPATIAL_AXIS,
    ExampleConfig,
    TooManyJoints,
    collate,
    key_generator,
    make_example,
)

from .data_assets import chain_asset, make_asset, star_skeleton, tree_skeleton

TRAIN = ExampleConfig(
    num_points=256, max_joints=16, sibling_order="random", pose_probability=1.0, max_angle=45.0
)
EVAL = ExampleConfig(num_points=256, max_joints=16)


def bone_lengths(joints, parents):
    children = np.flatnonzero(parents >= 0)
    return np.linalg.norm(joints[children] - joints[parents[children]], axis=1)


def assert_bfs(parents):
    """Root first, every parent before its child, and depths never decreasing (breadth first)."""
    assert parents[0] == -1 and (parents[1:] >= 0).all()
    assert (parents[1:] < np.arange(1, len(parents))).all()
    depth = np.zeros(len(parents), int)
    for k in range(1, len(parents)):
        depth[k] = depth[parents[k]] + 1
    assert (np.diff(depth) >= 0).all()


def test_random_sibling_orders_are_valid_bfs_and_cover_all_orders():
    star = make_asset("star", *star_skeleton())
    tree = make_asset("tree", *tree_skeleton())
    rng = np.random.default_rng(0)
    star_orders = set()
    for _ in range(200):
        example = make_example(star, TRAIN, rng)
        assert_bfs(example.parents)
        star_orders.add(tuple(example.order))
        assert_bfs(make_example(tree, TRAIN, rng).parents)
    # A root with three children: 3! = 6 orders, the root always first.
    assert len(star_orders) == 6 and all(order[0] == 0 for order in star_orders)


def test_evaluation_uses_the_index_order_and_no_augmentation():
    asset = make_asset("tree", *tree_skeleton())
    example = make_example(asset, EVAL, np.random.default_rng(0))
    assert np.array_equal(example.order, np.arange(8)) and example.scale == 1.0
    assert np.allclose(example.joints, asset.rig.joints)
    assert np.allclose(example.feature_size, asset.feature_size)


@pytest.mark.parametrize("pose_probability", [0.0, 1.0])
def test_spatial_order_sorts_siblings_along_the_axis_of_the_joints_seen(pose_probability):
    asset = make_asset("tree", *tree_skeleton())
    configs = [
        ExampleConfig(
            num_points=64,
            max_joints=16,
            sibling_order=order,
            keep_mesh=True,
            pose_probability=pose_probability,
        )
        for order in ("index", "spatial")
    ]
    for seed in range(10):
        # the same draws (the order draws none): the same example up to the joints' order
        index, spatial = (make_example(asset, c, np.random.default_rng(seed)) for c in configs)
        assert_bfs(spatial.parents)
        key = spatial.joints @ SPATIAL_AXIS
        for parent in range(len(spatial.parents)):
            children = np.flatnonzero(spatial.parents == parent)
            assert (np.diff(children) == 1).all() and (np.diff(key[children]) >= 0).all()
        assert np.array_equal(index.order, np.arange(8))
        assert np.allclose(spatial.joints, index.joints[spatial.order])
        assert np.allclose(spatial.skin, index.skin[:, spatial.order])
        assert np.allclose(spatial.mesh[2], index.mesh[2][:, spatial.order])
        assert np.allclose(spatial.feature_size, index.feature_size[spatial.order])
        # the same tree: every (child, parent) pair of stored joints survives
        pairs = lambda e: {(e.order[k], e.order[p]) for k, p in enumerate(e.parents) if p >= 0}  # noqa: E731
        assert pairs(spatial) == pairs(index)
    # the tree's order does change (else this test would not see the reordering)
    assert not np.array_equal(spatial.order, index.order)


def test_an_unknown_sibling_order_is_refused():
    with pytest.raises(ValueError, match="sibling_order 'sorted'"):
        ExampleConfig(sibling_order="sorted")


def test_pose_augmentation_keeps_bone_lengths_up_to_the_renormalisation_scale():
    asset = make_asset("tree", *tree_skeleton())
    rng = np.random.default_rng(3)
    for _ in range(20):
        example = make_example(asset, TRAIN, rng)
        original = asset.rig.joints[example.order]
        expected = bone_lengths(original, example.parents) * example.scale
        assert np.allclose(bone_lengths(example.joints, example.parents), expected, atol=1e-5)
        assert np.allclose(example.feature_size, asset.feature_size[example.order] * example.scale)
        assert np.allclose(np.linalg.norm(example.normals, axis=1), 1, atol=1e-5)
        # Back in the metric frame of the posed points: centred, longest side of the box 1.
        low, high = example.points.min(0), example.points.max(0)
        assert np.allclose(low + high, 0, atol=1e-5) and (high - low).max() == pytest.approx(1, abs=1e-5)
        assert np.allclose(example.skin.sum(1), 1, atol=1e-5)
    # The pose is not a rigid motion: distances between joints that share no bone change.
    pairwise = lambda x: np.linalg.norm(x[:, None] - x[None], axis=-1)  # noqa: E731
    assert not np.allclose(pairwise(example.joints) / example.scale, pairwise(original), atol=1e-3)


def test_pose_probability_zero_keeps_the_rest_pose():
    asset = chain_asset(4)
    config = ExampleConfig(num_points=64, max_joints=16, sibling_order="random", pose_probability=0.0)
    example = make_example(asset, config, np.random.default_rng(0))
    assert example.scale == 1.0 and np.allclose(example.joints, asset.rig.joints)


def test_too_many_joints_is_refused():
    asset = chain_asset(4)  # 6 joints
    with pytest.raises(TooManyJoints):
        make_example(asset, ExampleConfig(num_points=16, max_joints=5), np.random.default_rng(0))


def test_key_generator_depends_on_seed_and_key_only():
    draw = lambda seed, key: key_generator(seed, key).random()  # noqa: E731
    assert draw(0, "a") == draw(0, "a")
    assert len({draw(0, "a"), draw(0, "b"), draw(1, "a")}) == 3


def test_collate_pads_joints_and_follows_the_contract():
    examples = [make_example(chain_asset(i), EVAL, np.random.default_rng(i)) for i in (0, 4)]  # 2, 6 joints
    batch = collate(examples, max_joints=16)
    expected = {
        "points": (torch.float32, (2, 256, 3)),
        "normals": (torch.float32, (2, 256, 3)),
        "joints": (torch.float32, (2, 16, 3)),
        "parents": (torch.int64, (2, 16)),
        "num_joints": (torch.int64, (2,)),
        "joint_mask": (torch.bool, (2, 16)),
        "skin": (torch.float32, (2, 256, 16)),
        "feature_size": (torch.float32, (2, 16)),
    }
    for key, (dtype, shape) in expected.items():
        assert batch[key].dtype == dtype and tuple(batch[key].shape) == shape, key
    assert batch["__key__"] == ["tube_000", "tube_004"]
    assert batch["num_joints"].tolist() == [2, 6]
    assert batch["joint_mask"].sum(1).tolist() == [2, 6]
    assert (batch["parents"][0, 2:] == -1).all() and (batch["joints"][0, 2:] == 0).all()
    assert (batch["feature_size"][1, 6:] == 0).all() and (batch["skin"][1, :, 6:] == 0).all()
    assert torch.allclose(batch["skin"].sum(-1), torch.ones(2, 256), atol=1e-5)
