"""Area-weighted surface sampling (rig_lightning/data/sampling.py)."""

import numpy as np
import pytest

from rig_lightning.data.sampling import sample_surface

from .data_assets import distance_weights, tube_mesh


def two_triangles():
    """Triangle A (area 1.5) in z=0 and triangle B (area 0.5) in x=0, sharing no vertex."""
    vertices = np.array([[0, 0, 0], [3, 0, 0], [0, 1, 0], [0, 0, 5], [0, 1, 5], [0, 0, 6]], np.float32)
    return vertices, np.array([[0, 1, 2], [3, 4, 5]])


def test_samples_follow_area_and_lie_on_their_faces():
    vertices, faces = two_triangles()
    points, normals, _ = sample_surface(vertices, faces, None, 20000, np.random.default_rng(0))
    on_a = np.isclose(points[:, 2], 0)
    assert on_a.mean() == pytest.approx(0.75, abs=0.02)
    # Inside triangle A: x >= 0, y >= 0, x / 3 + y <= 1; B: y >= 0, z >= 5, y + (z - 5) <= 1.
    a, b = points[on_a], points[~on_a]
    assert (a[:, :2] >= -1e-6).all() and (a[:, 0] / 3 + a[:, 1] <= 1 + 1e-5).all()
    assert np.allclose(b[:, 0], 0) and (b[:, 1] + b[:, 2] - 5 <= 1 + 1e-5).all()
    assert np.allclose(np.abs(normals[on_a]), [0, 0, 1]) and np.allclose(np.abs(normals[~on_a]), [1, 0, 0])


def test_weights_are_interpolated_and_sum_to_one():
    vertices, faces = tube_mesh()
    joints = np.array([[-0.4, 0, 0], [0, 0, 0], [0.4, 0, 0]])
    weights = distance_weights(vertices, joints)
    points, normals, point_weights = sample_surface(vertices, faces, weights, 512, np.random.default_rng(1))
    assert points.shape == normals.shape == (512, 3) and point_weights.shape == (512, 3)
    assert points.dtype == normals.dtype == point_weights.dtype == np.float32
    assert np.allclose(point_weights.sum(1), 1, atol=1e-5) and (point_weights >= 0).all()
    assert np.allclose(np.linalg.norm(normals, axis=1), 1, atol=1e-5)
    # Points near the left end are mostly bound to the left joint.
    left = points[:, 0] < -0.35
    assert (point_weights[left].argmax(1) == 0).all()


def test_same_generator_state_gives_same_samples():
    vertices, faces = tube_mesh()
    first = sample_surface(vertices, faces, None, 64, np.random.default_rng(7))
    again = sample_surface(vertices, faces, None, 64, np.random.default_rng(7))
    other = sample_surface(vertices, faces, None, 64, np.random.default_rng(8))
    assert np.array_equal(first[0], again[0]) and not np.array_equal(first[0], other[0])


def test_degenerate_faces_are_never_chosen_and_an_empty_surface_is_an_error():
    vertices, faces = two_triangles()
    flat = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]])  # collinear: zero area
    vertices = np.concatenate([vertices, flat])
    faces = np.concatenate([[[6, 7, 8]], faces])
    points, _, _ = sample_surface(vertices, faces, None, 2000, np.random.default_rng(0))
    assert not (np.isclose(points[:, 1], 0) & np.isclose(points[:, 2], 0) & (points[:, 0] > 0.01)).any()
    with pytest.raises(ValueError, match="positive area"):
        sample_surface(vertices, [[6, 7, 8]], None, 10, np.random.default_rng(0))
