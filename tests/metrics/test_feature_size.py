"""feature_size on shapes whose local radius is known."""

import numpy as np
import pytest
import trimesh

from rig_lightning.metrics.functional import feature_size


def test_joints_on_the_axis_of_a_long_cylinder():
    # Rays perpendicular to a bone along the axis hit the wall at the radius (the 64-gon's faces
    # are within 0.12% of it); a ray along the axis would travel to the caps, 0.7 to 1.0 away.
    cylinder = trimesh.creation.cylinder(radius=0.1, height=2.0, sections=64)
    joints = [[0, 0, 0], [0, 0, 0.3], [0, 0, -0.3]]
    sizes = feature_size(cylinder.vertices, cylinder.faces, joints, [-1, 0, 0])
    np.testing.assert_allclose(sizes, 0.1, rtol=2e-3)


def test_rays_are_evenly_spaced_in_the_perpendicular_plane():
    # In a long square box of half-width 0.1, a ray at angle a in the cross-section travels
    # 0.1 / max(|cos a|, |sin a|); the box's 90-degree symmetry makes the fan's phase irrelevant.
    box = trimesh.creation.box(extents=[0.2, 0.2, 2.0])
    angles = 2 * np.pi * np.arange(14) / 14
    expected = np.mean(0.1 / np.maximum(np.abs(np.cos(angles)), np.abs(np.sin(angles))))
    sizes = feature_size(box.vertices, box.faces, [[0, 0, -0.2], [0, 0, 0.2]], [-1, 0])
    np.testing.assert_allclose(sizes, expected, rtol=1e-6)


@pytest.mark.parametrize(
    ("joints", "parents"),
    [([[0, 0, 0]], [-1]), ([[0, 0, 0], [0, 0, 0]], [-1, 0])],  # no bone; a zero-length bone
    ids=["single-joint", "zero-length-bone"],
)
def test_joint_without_usable_bone_shoots_over_the_sphere(joints, parents):
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.3)
    sizes = feature_size(sphere.vertices, sphere.faces, joints, parents)
    np.testing.assert_allclose(sizes, 0.3, rtol=3e-3)


def test_falls_back_to_the_nearest_surface_when_no_ray_hits():
    # An open mesh: one large triangle in the plane z = 1. Rays perpendicular to a bone along z
    # run parallel to it and miss, so each joint gets its distance to the plane.
    vertices = [[-10, -10, 1], [10, -10, 1], [0, 10, 1]]
    sizes = feature_size(vertices, [[0, 1, 2]], [[0, 0, 0], [0, 0, 0.5]], [-1, 0])
    np.testing.assert_allclose(sizes, [1.0, 0.5], rtol=1e-9)


def test_needs_faces():
    with pytest.raises(ValueError):
        feature_size(np.zeros((3, 3)), np.zeros((0, 3), dtype=int), [[0, 0, 0]], [-1])
