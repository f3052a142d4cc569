"""A trained network applied to one mesh (model input frame): surface samples, the best of N
skeletons, skin weights for every vertex, and the rigged files `rig` and `predict` write.

- `generate_skeleton`: `points` area-weighted surface samples with face normals
  (`data.sample_surface`), `samples` candidate skeletons, the one with the highest score kept (the
  mean log-probability the model gives its choices: each joint's parent and the stop, and with a
  joint pointer the point each joint comes from), whatever its joint count;
- `skin_mesh`: a mesh of at most `skin_points` (2048) vertices has each vertex as a query of the
  network (with its vertex normal); a larger one is queried at `skin_points` surface samples and
  every vertex blends its nearest samples, so the time no longer grows with the vertex count
  (`skin_points` 0: every vertex a query, in chunks of `SKIN_CHUNK` so memory stays bounded).
  Each vertex keeps its 4 largest weights, renormalised (what glTF's JOINTS_0/WEIGHTS_0 hold);
- `write_outputs`: `<name>.glb` and/or `<name>.fbx`, `<name>_rig.txt` (RigNet rig_info) and
  `<name>.png` (a preview).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from rig_lightning.data.sampling import face_areas_normals, sample_surface
from rig_lightning.io import blender
from rig_lightning.io.gltf_writer import top_influences, write_gltf
from rig_lightning.io.rignet import write_rig_info
from rig_lightning.model import RigAnything, Skeleton
from rig_lightning.model_files import ModelError, generation_of
from rig_lightning.rig import Rig
from rig_lightning.viz import figure_to_png, skeleton_figure

SKIN_CHUNK = 32768  # vertices per skinning call: bounds the (Q, d) query features in memory
INFLUENCES = 4  # weights kept per vertex (glTF's JOINTS_0/WEIGHTS_0)
NEIGHBOURS = 4  # surface samples blended per vertex with --skin_points
PREVIEW_VERTICES = 4000  # vertices drawn in the preview (evenly strided)


@dataclass
class RigOptions:
    """How skeletons are generated (see `rig` for the meaning of each field)."""

    samples: int = 4
    seed: int = 0
    temperature: float = 1.0
    pointer_temperature: float | None = None  # None: `temperature`
    max_joints: int = 64
    min_joints: int = 0
    points: int | None = None  # None: the model's config.num_points
    skin_points: int = 2048  # 0: every vertex through the network; else see `skin_mesh`


def generation_options(
    network: RigAnything,
    samples: int | None,
    temperature: float | None,
    pointer_temperature: float | None,
    max_joints: int | None,
    default_samples: int,
    min_joints: int = 0,
) -> dict:
    """The generation fields of `RigOptions` / `EvalOptions`: each argument that is None taken
    from the model's generation settings (`default_samples` where they name no count;
    `max_joints` None: the model's limit). Raises ModelError unless samples >= 1, the
    temperatures >= 0, max_joints >= 1 and 0 <= min_joints <= max_joints with min_joints at most
    the model's limit (what `rig`, `rig_mesh` and `evaluate` accept)."""
    generation = generation_of(network).overridden(temperature, pointer_temperature, samples, default_samples)
    limit = network.config.max_joints
    max_joints = limit if max_joints is None else max_joints
    temperatures = [t for t in (generation.temperature, generation.pointer_temperature) if t is not None]
    if generation.num_samples < 1 or min(temperatures) < 0:
        raise ModelError(
            f"--samples must be at least 1 and --temperature, --pointer_temperature at least 0; got "
            f"{generation.num_samples}, {generation.temperature}, {generation.pointer_temperature}"
        )
    if max_joints < 1 or not 0 <= min_joints <= max_joints or min_joints > limit:
        raise ModelError(
            f"need --max_joints >= 1, 0 <= --min_joints <= --max_joints and --min_joints <= {limit} "
            f"(the model's limit); got {max_joints} and {min_joints}"
        )
    return {
        "samples": generation.num_samples,
        "temperature": generation.temperature,
        "pointer_temperature": generation.pointer_temperature,
        "max_joints": max_joints,
    }


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit vertex normals (V, 3) float32: the area-weighted mean of the normals of the faces
    around each vertex; zero for vertices that no face with an area uses."""
    faces = np.asarray(faces, np.int64)
    areas, normals = face_areas_normals(vertices, faces)
    weighted = np.repeat(normals * areas[:, None], 3, axis=0)  # one row per face corner
    corners = faces.reshape(-1)
    summed = np.stack(
        [np.bincount(corners, weights=weighted[:, d], minlength=len(vertices)) for d in range(3)], axis=1
    )
    length = np.linalg.norm(summed, axis=1, keepdims=True)
    return np.divide(summed, length, out=np.zeros_like(summed), where=length > 0).astype(np.float32)


def generate_skeleton(
    model: RigAnything, vertices: np.ndarray, faces: np.ndarray, options: RigOptions
) -> tuple[Skeleton, np.ndarray, np.ndarray]:
    """Sample the surface of a mesh (model input frame) and generate the best of
    `options.samples` skeletons. Returns the skeleton, the points and their normals (L, 3)."""
    num_points = options.points or model.config.num_points
    points, normals, _ = sample_surface(
        vertices, faces, None, num_points, np.random.default_rng(options.seed)
    )
    generator = torch.Generator().manual_seed(options.seed)
    (skeleton,) = model.generate(
        torch.from_numpy(points)[None],
        torch.from_numpy(normals)[None],
        max_joints=options.max_joints,
        min_joints=options.min_joints,
        temperature=options.temperature,
        pointer_temperature=options.pointer_temperature,
        num_samples=options.samples,
        generator=generator,
    )
    return skeleton, points, normals


def keep_largest(weights: np.ndarray, count: int | None = INFLUENCES) -> np.ndarray:
    """Weights (V, K) with only the `count` largest of each row kept, renormalised to sum 1, the
    others zero (float32); None keeps them all."""
    if count is None or count >= weights.shape[1]:
        return np.asarray(weights, np.float32)
    ids, values = top_influences(weights, count)
    kept = np.zeros(weights.shape, np.float32)
    np.put_along_axis(kept, ids, values, axis=1)
    return kept


def skin_vertices(
    model: RigAnything,
    points: np.ndarray | torch.Tensor,
    normals: np.ndarray | torch.Tensor,
    skeleton: Skeleton,
    vertices: np.ndarray | torch.Tensor,
    vertex_normal: np.ndarray | torch.Tensor,
    influences: int | None = INFLUENCES,
    chunk: int = SKIN_CHUNK,
) -> np.ndarray:
    """Skin weights (V, K) float32 of every vertex over the skeleton's joints (model input frame):
    (L, 3) points and normals, (V, 3) vertices and vertex normals, each vertex a query of the
    network. `influences`: see `keep_largest`. Vertices go through the network `chunk` at a time."""
    as_tensor = torch.as_tensor
    cloud, cloud_normals = as_tensor(points)[None], as_tensor(normals)[None]
    vertices, vertex_normal = as_tensor(vertices), as_tensor(vertex_normal)
    weights = np.zeros((len(vertices), len(skeleton.joints)), np.float32)
    for start in range(0, len(vertices), chunk):
        part = slice(start, start + chunk)
        (dense,) = model.skin_weights(
            cloud, cloud_normals, [skeleton], query=[vertices[part]], query_normals=[vertex_normal[part]]
        )  # (Q, K)
        weights[part] = keep_largest(dense.cpu().numpy(), influences)
    return weights


def blend_nearest(
    anchors: np.ndarray, anchor_weights: np.ndarray, vertices: np.ndarray, chunk: int = SKIN_CHUNK
) -> np.ndarray:
    """Weights (V, K) of vertices from weights (M, K) known at anchor points (M, 3): the
    inverse-distance blend of the `NEIGHBOURS` nearest anchors (a vertex on an anchor takes
    that anchor's weights), then the `INFLUENCES` largest kept."""
    from scipy.spatial import cKDTree

    tree = cKDTree(anchors)
    weights = np.zeros((len(vertices), anchor_weights.shape[1]), np.float32)
    for start in range(0, len(vertices), chunk):
        part = slice(start, start + chunk)
        distance, index = tree.query(vertices[part], k=min(NEIGHBOURS, len(anchors)))  # (Q, n)
        distance, index = distance.reshape(len(index), -1), index.reshape(len(index), -1)
        inverse = 1.0 / np.maximum(distance, 1e-12)
        blend = inverse / inverse.sum(1, keepdims=True)
        weights[part] = keep_largest(np.einsum("qn,qnk->qk", blend, anchor_weights[index]))
    return weights


def skin_mesh(
    model: RigAnything,
    points: np.ndarray,
    normals: np.ndarray,
    skeleton: Skeleton,
    vertices: np.ndarray,
    faces: np.ndarray,
    options: RigOptions,
) -> tuple[np.ndarray, np.ndarray]:
    """Top-`INFLUENCES` skin weights (V, K) and vertex normals (V, 3) of a mesh (model input frame).

    Every vertex is a query of the network, unless `options.skin_points` is set and the mesh has
    more vertices: then that many area-weighted surface samples are (the network's own input
    kind), and each vertex blends the weights of its nearest samples (`blend_nearest`)."""
    normal = vertex_normals(vertices, faces)  # a uniform scale and a shift leave normals unchanged
    if not options.skin_points or len(vertices) <= options.skin_points:
        return skin_vertices(model, points, normals, skeleton, vertices, normal), normal
    rng = np.random.default_rng(options.seed + 1)  # not the generation samples' draws
    anchors, anchor_normals, _ = sample_surface(vertices, faces, None, options.skin_points, rng)
    anchor_weights = skin_vertices(model, points, normals, skeleton, anchors, anchor_normals, influences=None)
    return blend_nearest(anchors, anchor_weights, vertices), normal


def write_outputs(
    out: Path,
    name: str,
    vertices: np.ndarray,
    faces: np.ndarray,
    rig: Rig,
    normals: np.ndarray,
    formats: tuple[str, ...] = ("glb",),
    fbx_preset: str = "blender",
) -> dict[str, str]:
    """Write `<name>.glb` and/or `<name>.fbx` (`formats`), `<name>_rig.txt` and `<name>.png` into
    `out`; returns their paths."""
    paths = {kind: out / f"{name}.{kind}" for kind in formats}
    paths |= {"rig_txt": out / f"{name}_rig.txt", "png": out / f"{name}.png"}
    glb = out / f"{name}.glb"  # the FBX is made from it
    write_gltf(glb, vertices, faces, rig, normals=normals)
    if "fbx" in formats:
        try:
            blender.write_fbx(glb, paths["fbx"], fbx_preset)
        finally:  # the GLB was only the FBX's source: not left behind when the FBX fails
            if "glb" not in formats:
                glb.unlink()
    write_rig_info(paths["rig_txt"], rig)
    shown = vertices[:: max(1, len(vertices) // PREVIEW_VERTICES)]
    figure = skeleton_figure(
        [shown], [{"predicted": (rig.joints, rig.parents)}], titles=[f"{name}: {rig.num_joints} joints"]
    )
    figure_to_png(figure, paths["png"])
    return {kind: str(path) for kind, path in paths.items()}
