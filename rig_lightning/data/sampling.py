"""Area-weighted surface sampling of a triangle mesh, with face normals and skin weights.

Used by the training pipeline (fresh points each time a sample is seen) and by the `rig`
command for meshes at inference, so it takes plain numpy arrays and a seeded generator.
"""
from __future__ import annotations

import numpy as np


def face_areas_normals(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Area (F,) and unit normal (F, 3) of every triangle; degenerate faces get a zero normal."""
    corners = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    doubled = np.linalg.norm(cross, axis=1)
    normals = cross / np.maximum(doubled, 1e-300)[:, None]
    return doubled / 2, normals


def sample_surface(
    vertices: np.ndarray,
    faces: np.ndarray,
    weights: np.ndarray | None,
    num_points: int,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Sample `num_points` points uniformly over the surface area of a mesh.

    Args:
        vertices: (V, 3) vertex positions.
        faces: (F, 3) vertex indices of the triangles.
        weights: (V, K) per-vertex skin weights, or None (e.g. a mesh to be rigged).
        num_points: number of samples L.
        rng: the generator that draws the faces and barycentric coordinates.

    Returns:
        points (L, 3) float32, normals (L, 3) float32 (unit normal of the face each point lies
        on, following the face's winding), and point_weights (L, K) float32, the skin weights
        interpolated barycentrically from the face's corners (None when `weights` is None).

    Raises:
        ValueError: the mesh has no face with a positive area.
    """
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    areas, face_normals = face_areas_normals(vertices, faces)
    total = areas.sum()
    if not np.isfinite(total) or total <= 0:
        raise ValueError("the mesh has no face with a positive area to sample from")
    # Inverse-CDF sampling of faces by area; cheaper than rng.choice(p=...) for large meshes.
    cdf = np.cumsum(areas)
    chosen = np.minimum(np.searchsorted(cdf, rng.random(num_points) * cdf[-1], side="right"), len(faces) - 1)
    # Uniform barycentric coordinates: fold points of the unit square's upper triangle back.
    u, v = rng.random(num_points), rng.random(num_points)
    fold = u + v > 1
    u[fold], v[fold] = 1 - u[fold], 1 - v[fold]
    bary = np.stack([1 - u - v, u, v], axis=1)  # (L, 3)
    corners = faces[chosen]  # (L, 3)
    points = np.einsum("lc,lcd->ld", bary, np.asarray(vertices, dtype=np.float64)[corners])
    point_weights = None
    if weights is not None:
        point_weights = np.einsum("lc,lck->lk", bary, np.asarray(weights, dtype=np.float64)[corners])
        # Rows are convex combinations of rows summing to 1; renormalise away rounding.
        point_weights /= np.maximum(point_weights.sum(1, keepdims=True), 1e-12)
        point_weights = point_weights.astype(np.float32)
    return points.astype(np.float32), face_normals[chosen].astype(np.float32), point_weights
