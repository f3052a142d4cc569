"""Tests of the rig data model: validation, BFS, FK/LBS, pose augmentation, frames."""

import itertools

import numpy as np
import pytest

from rig_lightning.rig import (
    Frame,
    Rig,
    RigError,
    axis_angle_matrices,
    bfs_order,
    forward_kinematics,
    linear_blend_skinning,
    pose_augment,
    posed_joints,
    random_rotations,
)

# root 0 with children 1, 2, 3; joint 1 has children 4, 5; joint 3 has child 6
PARENTS = np.array([-1, 0, 0, 0, 1, 1, 3])


def make_rig(num_vertices=20, seed=0):
    rng = np.random.default_rng(seed)
    joints = rng.normal(size=(len(PARENTS), 3))
    weights = rng.random((num_vertices, len(PARENTS)))
    return Rig(joints, PARENTS, weights=weights / weights.sum(1, keepdims=True))


def is_bfs(parents):
    return parents[0] == -1 and all(0 <= p < k for k, p in enumerate(parents) if k > 0)


def test_validate_accepts_a_good_rig():
    rig = make_rig()
    assert rig.validate(num_vertices=20, max_joints=64) is rig


@pytest.mark.parametrize(
    "parents, message",
    [
        ([-1, 0, -1], "exactly one root, found 2"),
        ([1, 2, 0], "exactly one root, found 0"),
        ([-1, 2, 1], "joint 1 is on a cycle"),
        ([-1, 0, 7], "joint 2 has parent 7"),
    ],
)
def test_validate_rejects_broken_trees(parents, message):
    with pytest.raises(RigError, match=message):
        Rig(np.zeros((3, 3)), parents).validate()


def test_validate_rejects_bad_values():
    rig = make_rig()
    with pytest.raises(RigError, match="more than the limit of 4"):
        rig.validate(max_joints=4)
    with pytest.raises(RigError, match="the mesh has 21"):
        rig.validate(num_vertices=21)
    nan_rig = make_rig()
    nan_rig.joints[2, 1] = np.nan
    with pytest.raises(RigError, match="joint 2 is not finite"):
        nan_rig.validate()
    off = make_rig()
    off.weights[5] *= 0.5
    with pytest.raises(RigError, match="vertex 5 sum to 0.5000"):
        off.validate()
    negative = make_rig()
    negative.weights[3, 0] = -0.1
    with pytest.raises(RigError, match="vertex 3 are negative"):
        negative.validate()


def test_deterministic_bfs_order():
    # shuffle the joints so that BFS has real work to do
    rig = make_rig().reordered(np.array([6, 2, 4, 0, 5, 3, 1]))
    bfs = rig.bfs()
    assert is_bfs(bfs.parents)
    # siblings in increasing *current* index: the root's children joint_1, 2, 3 now have
    # indices 6, 1, 5, and joint_1's children joint_4, 5 have indices 2, 4
    assert [int(name.split("_")[1]) for name in bfs.names] == [0, 2, 3, 1, 6, 4, 5]
    np.testing.assert_array_equal(bfs.parents, [-1, 0, 0, 0, 2, 3, 3])


def test_random_sibling_orders_are_valid_and_cover_every_order():
    rig = make_rig()
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(400):
        bfs = rig.bfs(rng)
        assert is_bfs(bfs.parents)
        # the re-indexed rig describes the same tree: every (child, parent) name pair survives
        pairs = {(bfs.names[k], bfs.names[p]) for k, p in enumerate(bfs.parents) if p >= 0}
        assert pairs == {(rig.names[k], rig.names[p]) for k, p in enumerate(PARENTS) if p >= 0}
        # the same joint keeps its own weights column
        for new, name in enumerate(bfs.names):
            np.testing.assert_array_equal(bfs.weights[:, new], rig.weights[:, rig.names.index(name)])
        seen.add(tuple(bfs.names))
    # root's children 1,2,3 in any of 3! orders, times joint 1's children 4,5 in 2 orders
    assert len(seen) == 12
    firsts = {order[1:4] for order in seen}
    assert firsts == {tuple(f"joint_{k}" for k in p) for p in itertools.permutations([1, 2, 3])}


def test_bfs_order_by_key_sorts_each_parents_children():
    # root 0's children 1, 2, 3 with keys 0.5, 0.9, 0.1 -> 3, 1, 2; joint 1's children 4, 5 with
    # equal keys stay in index order; BFS then visits 3's child 6 before 1's children
    key = np.array([0.0, 0.5, 0.9, 0.1, 0.3, 0.3, 0.0])
    assert list(bfs_order(PARENTS, key=key)) == [0, 3, 1, 2, 6, 4, 5]


def test_bfs_order_skips_cycles():
    assert list(bfs_order(np.array([-1, 2, 1]))) == [0]


def test_axis_angle_matches_a_hand_computed_rotation():
    rotation = axis_angle_matrices(np.array([[0.0, 0.0, 1.0]]), np.array([np.pi / 2]))[0]
    np.testing.assert_allclose(rotation @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-12)


def test_forward_kinematics_on_a_hand_computed_chain():
    # a chain along x: 0 at origin, 1 at x=1, 2 at x=2; rotate joint 1 by 90 degrees about z
    joints = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]])
    rotations = np.tile(np.eye(3), (3, 1, 1))
    rotations[1] = axis_angle_matrices(np.array([[0.0, 0, 1]]), np.array([np.pi / 2]))[0]
    transforms = forward_kinematics(joints, np.array([-1, 0, 1]), rotations)
    np.testing.assert_allclose(
        posed_joints(joints, transforms), [[0, 0, 0], [1, 0, 0], [1, 1, 0]], atol=1e-12
    )
    # a point rigidly bound to joint 1, halfway along bone 1->2, ends halfway up the rotated bone
    point = linear_blend_skinning(np.array([[1.5, 0, 0]]), np.array([[0.0, 1, 0]]), transforms)
    np.testing.assert_allclose(point, [[1, 0.5, 0]], atol=1e-12)
    # a point split half/half between joints 0 and 1 lands on the average of both transforms
    point = linear_blend_skinning(np.array([[2.0, 0, 0]]), np.array([[0.5, 0.5, 0]]), transforms)
    np.testing.assert_allclose(point, [[1.5, 0.5, 0]], atol=1e-12)


def test_forward_kinematics_keeps_bone_lengths():
    rig = make_rig()
    rng = np.random.default_rng(1)
    transforms = forward_kinematics(rig.joints, rig.parents, random_rotations(rig.num_joints, 45, rng))
    posed = posed_joints(rig.joints, transforms)
    bones = lambda j: np.linalg.norm(j[1:] - j[PARENTS[1:]], axis=1)  # noqa: E731
    np.testing.assert_allclose(bones(posed), bones(rig.joints.astype(np.float64)), rtol=1e-6)
    np.testing.assert_allclose(posed[0], rig.joints[0], atol=1e-6)  # the root never moves


def test_random_rotations_respect_the_maximum_angle():
    rotations = random_rotations(500, 30.0, np.random.default_rng(2))
    angles = np.degrees(np.arccos(np.clip((np.trace(rotations, axis1=1, axis2=2) - 1) / 2, -1, 1)))
    assert angles.max() <= 30.0 + 1e-6 and angles.max() > 25.0
    assert angles[0] == 0.0


def test_pose_augment_keeps_normals_unit_and_bone_lengths():
    rig = make_rig(num_vertices=200)
    rng = np.random.default_rng(3)
    points = rng.normal(size=(200, 3))
    normals = rng.normal(size=(200, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    new_points, new_normals, new_joints = pose_augment(points, normals, rig, rig.weights, rng, 45.0)
    np.testing.assert_allclose(np.linalg.norm(new_normals, axis=1), 1.0, rtol=1e-5)
    lengths = lambda j: np.linalg.norm(j[1:] - j[PARENTS[1:]], axis=1)  # noqa: E731
    np.testing.assert_allclose(lengths(new_joints), lengths(rig.joints), rtol=1e-4)
    assert np.abs(new_points - points).max() > 1e-2  # it did move something


def test_pose_augment_with_zero_angle_is_the_identity():
    rig = make_rig(num_vertices=50)
    rng = np.random.default_rng(4)
    points = rng.normal(size=(50, 3)).astype(np.float32)
    normals = points / np.linalg.norm(points, axis=1, keepdims=True)
    new_points, new_normals, new_joints = pose_augment(points, normals, rig, rig.weights, rng, 0.0)
    np.testing.assert_allclose(new_points, points, atol=1e-5)
    np.testing.assert_allclose(new_normals, normals, atol=1e-5)
    np.testing.assert_allclose(new_joints, rig.joints, atol=1e-5)


def test_frame_round_trip_and_unit_longest_side():
    rng = np.random.default_rng(5)
    vertices = rng.uniform([-3, 10, 0], [5, 12, 1], size=(100, 3))  # longest side along x: 8
    frame = Frame.of(vertices)
    unit = frame.to_unit(vertices)
    extent = unit.max(0) - unit.min(0)
    np.testing.assert_allclose(extent.max(), 1.0, rtol=1e-6)
    np.testing.assert_allclose((unit.max(0) + unit.min(0)) / 2, 0.0, atol=1e-6)
    np.testing.assert_allclose(frame.from_unit(unit), vertices, atol=1e-5)
    assert frame.scale == pytest.approx(1 / 8, rel=1e-3)


def test_frame_of_a_degenerate_mesh_is_an_error():
    with pytest.raises(RigError, match="no extent"):
        Frame.of(np.ones((4, 3)))
