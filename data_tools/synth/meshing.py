"""From primitives to a closed triangle mesh: resolution choice, marching cubes, checks.

Marching cubes on the signed distance of the union gives one outer surface, so parts that
overlap leave no faces inside the solid. The voxel size is chosen for a target vertex count
from the parts' surface area; parts are thickened to a radius the grid can resolve, so thin
limbs neither vanish nor break into islands. Loose layers (clothing, props; see `layers`) are
meshed in the same grid as separate closed pieces, and every vertex is labelled with its layer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from skimage.measure import marching_cubes

from .layers import Layers

MIN_VERTICES, MAX_VERTICES = 2000, 10000
VERTICES_PER_AREA = 1.5  # marching cubes: ~1.5 vertices per voxel face of surface
MIN_RADIUS_VOXELS = 1.3  # thinnest part radius, in voxels
INSIDE_VOXELS = 0.3  # a joint must lie this deep inside the surface
SPECK_VERTICES = 50  # pieces this small beside the main surface are sampling artefacts
COARSE = 2.0  # voxel size of the measuring pass, relative to the first estimate
COARSE_BIAS = 0.87  # the measuring pass thickens thin parts more, overstating their surface


@dataclass
class Solid:
    """A meshed body with its loose layers, and the (thickened) layers it was meshed from."""

    vertices: np.ndarray  # (V, 3) float64
    faces: np.ndarray  # (F, 3) int64, outward winding
    layers: Layers
    step: float  # voxel size
    part_distances: np.ndarray  # (P, V) signed distance from each body part to each vertex
    labels: np.ndarray  # (V,) the layer of each vertex: 0 the body, k the item k - 1


def voxel_size(area: float, target_vertices: int) -> float:
    """Voxel size that gives about `target_vertices` vertices for a surface of `area`
    (overlaps make it an estimate)."""
    return float(np.sqrt(VERTICES_PER_AREA * area / target_vertices))


def march(layers: Layers, step: float) -> tuple[np.ndarray, np.ndarray]:
    """Marching cubes of the layers' zero level on a grid of `step`, faces wound outward."""
    low, high = layers.bounds()
    origin = low - 2 * step  # the padding keeps the surface off the grid border: it closes
    shape = tuple(int(n) for n in np.ceil((high - low) / step).astype(int) + 5)
    values = layers.grid(origin, step, shape)
    values[values == 0] = 1e-9  # exact zeros at grid nodes make degenerate triangles
    vertices, faces, _, _ = marching_cubes(values, 0.0, spacing=(step,) * 3, allow_degenerate=False)
    vertices = vertices + origin
    # The sign of the enclosed volume tells the winding; flip it to point outward.
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    if np.einsum("ij,ij->i", a, np.cross(b, c)).sum() < 0:
        faces = faces[:, ::-1]
    return drop_specks(vertices, np.ascontiguousarray(faces, dtype=np.int64))


def pieces(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """The connected piece of every vertex (V,), numbered from 0."""
    edges = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(len(vertices),) * 2)
    return connected_components(graph, directed=False)[1]


def drop_specks(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Remove tiny separate pieces (a grid node that dips just inside a thin part next to the
    surface makes a closed speck of a few triangles); larger pieces are kept, for `defects`
    to judge."""
    labels = pieces(vertices, faces)
    if labels.max() == 0:
        return vertices, faces
    keep = (np.bincount(labels) >= SPECK_VERTICES)[labels]
    remap = np.cumsum(keep) - 1
    return vertices[keep], remap[faces[keep[faces[:, 0]]]]


def mesh_parts(layers: Layers, target_vertices: int, tries: int = 3) -> Solid:
    """Mesh the body and items of `layers` with about `target_vertices` vertices, in
    [MIN_VERTICES, MAX_VERTICES] unless `tries` corrections of the voxel size do not suffice.

    Overlapping parts make their summed area overstate the surface, so a coarse meshing first
    measures it (cheap: an eighth of the voxels) and sets the voxel size of the real one.
    """
    step = COARSE * voxel_size(layers.area(), target_vertices)
    vertices, faces = march(layers.thickened(step, MIN_RADIUS_VOXELS * step), step)
    for _ in range(tries):
        step *= float(np.sqrt(len(vertices) / target_vertices)) * COARSE_BIAS
        thick = layers.thickened(step, MIN_RADIUS_VOXELS * step)
        vertices, faces = march(thick, step)
        if MIN_VERTICES <= len(vertices) <= MAX_VERTICES:
            break
    distances, values = thick.evaluate(vertices)
    return Solid(vertices, faces, thick, step, distances, np.abs(values).argmin(0))


def defects(solid: Solid, joints: np.ndarray) -> list[str]:
    """What makes a solid unusable: vertex count out of range, a joint not inside the body, an
    open surface, a body in more than one piece, an item that did not survive meshing. Empty
    when it is fine; loose items may be pieces of their own."""
    problems = []
    if not MIN_VERTICES <= len(solid.vertices) <= MAX_VERTICES:
        problems.append(f"{len(solid.vertices)} vertices")
    depth = solid.layers.evaluate(joints)[1][0]
    if (depth > -INSIDE_VOXELS * solid.step).any():
        problems.append(f"joint {int(np.argmax(depth))} is not inside the mesh")
    mesh = trimesh.Trimesh(solid.vertices, solid.faces, process=False)
    if not mesh.is_watertight:
        problems.append("the mesh is not watertight")
    body_pieces = np.unique(pieces(solid.vertices, solid.faces)[solid.labels == 0])
    if len(body_pieces) != 1:
        problems.append(f"the body is in {len(body_pieces)} pieces")
    present = np.bincount(solid.labels, minlength=len(solid.layers.items) + 1)
    problems += [
        f"{item.kind}: lost in meshing" for item, count in zip(solid.layers.items, present[1:]) if count == 0
    ]
    return problems
