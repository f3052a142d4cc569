"""Area-weighted surface sampling of a triangle mesh, with face normals and skin weights.

Used by the training pipeline (fresh points each time a sample is seen) and by the `rig`
command for meshes at inference, so it takes plain numpy arrays and a seeded generator. A
`Surface` holds what every draw from one mesh shares (the faces' cumulative areas and unit
normals), so a training worker that keeps it (`data.cache`) pays for it once per asset.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def face_areas_normals(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Area (F,) and unit normal (F, 3) of every triangle; degenerate faces get a zero normal."""
    corners = np.asarray(vertices, dtype=np.float64)[np.asarray(faces)]
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    doubled = np.linalg.norm(cross, axis=1)
    normals = cross / np.maximum(doubled, 1e-300)[:, None]
    return doubled / 2, normals


@dataclass(frozen=True)
class Surface:
    """A triangle mesh ready for repeated area-weighted sampling (`Surface.of`, then `sample`)."""

    vertices: np.ndarray  # (V, 3), as given
    faces: np.ndarray  # (F, 3) integer vertex indices
    cdf: np.ndarray  # (F,) float64, cumulative face areas
    normals: np.ndarray  # (F, 3) float32, unit face normals (zero for degenerate faces)

    @classmethod
    def of(cls, vertices: np.ndarray, faces: np.ndarray) -> Surface:
        """The surface of a mesh; ValueError when no face has a positive area."""
        faces = np.asarray(faces).reshape(-1, 3)
        if faces.dtype.kind not in "iu":
            faces = faces.astype(np.int64)
        areas, normals = face_areas_normals(vertices, faces)
        total = areas.sum()
        if not np.isfinite(total) or total <= 0:
            raise ValueError("the mesh has no face with a positive area to sample from")
        return cls(np.asarray(vertices), faces, np.cumsum(areas), normals.astype(np.float32))

    @property
    def nbytes(self) -> int:
        """Bytes of the arrays this surface adds to its mesh's vertices and faces."""
        return self.cdf.nbytes + self.normals.nbytes

    def sample(
        self, weights: np.ndarray | None, num_points: int, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """`num_points` samples of this surface: see `sample_surface`."""
        # Inverse-CDF sampling of faces by area; cheaper than rng.choice(p=...) for large meshes.
        chosen = np.minimum(
            np.searchsorted(self.cdf, rng.random(num_points) * self.cdf[-1], side="right"),
            len(self.faces) - 1,
        )
        # Uniform barycentric coordinates: fold points of the unit square's upper triangle back.
        u, v = rng.random(num_points), rng.random(num_points)
        fold = u + v > 1
        u[fold], v[fold] = 1 - u[fold], 1 - v[fold]
        bary = np.stack([1 - u - v, u, v], axis=1)  # (L, 3)
        corners = self.faces[chosen]  # (L, 3)
        # Only the chosen corners go to float64: converting all V rows would cost more than the draw.
        points = np.einsum("lc,lcd->ld", bary, np.asarray(self.vertices)[corners].astype(np.float64))
        point_weights = None
        if weights is not None:
            point_weights = np.einsum("lc,lck->lk", bary, np.asarray(weights)[corners].astype(np.float64))
            # Rows are convex combinations of rows summing to 1; renormalise away rounding.
            point_weights /= np.maximum(point_weights.sum(1, keepdims=True), 1e-12)
            point_weights = point_weights.astype(np.float32)
        return points.astype(np.float32), self.normals[chosen], point_weights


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
    return Surface.of(vertices, faces).sample(weights, num_points, rng)
