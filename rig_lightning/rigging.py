"""`rig-lightning rig`: meshes in, rigged files out (docs/downstream.md).

For each input mesh:

1. load it (`io.mesh.load_mesh`: any trimesh-readable file; a rigged GLB's skin is ignored) and
   move it to the model input frame (`rig.Frame`: bounding box centred, longest side 1);
2. sample `points` surface points with face normals (area-weighted, `data.sample_surface`) and
   generate `samples` candidate skeletons; keep the one with the highest score, the mean
   log-probability the model gives its choices (each joint's parent and the stop, and with a
   joint pointer the point each joint comes from), so the most self-consistent skeleton wins,
   whatever its joint count;
3. predict skin weights for every mesh vertex: a mesh of at most `skin_points` (2048) vertices
   has each vertex as a query of the network (with its vertex normal); a larger one is queried
   at `skin_points` surface samples and every vertex blends its nearest samples, so the time no
   longer grows with the vertex count (`skin_points` 0: every vertex a query, in chunks of
   `SKIN_CHUNK` so memory stays bounded for meshes of millions of faces). Each vertex keeps its
   4 largest weights, renormalised (what glTF's JOINTS_0/WEIGHTS_0 hold);
4. write `<name>.glb` (the input mesh in its own units and placement, with an armature and skin)
   and/or `<name>.fbx` (that GLB through Blender, `io.blender.write_fbx`; `format`),
   `<name>_rig.txt` (RigNet rig_info, vertex ids in the input's vertex order) and `<name>.png`
   (a preview), and record the input in `summary.json`.

A broken input is recorded with its error in `summary.json` (and printed) and the run goes on.
"""
from __future__ import annotations

import importlib.util
import json
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import torch

from rig_lightning.data.sampling import face_areas_normals, sample_surface
from rig_lightning.export import ModelError, generation_of, load_model, resolve_model_path
from rig_lightning.io import blender
from rig_lightning.io.gltf import unique_names
from rig_lightning.io.gltf_writer import top_influences, write_gltf
from rig_lightning.io.mesh import RigFileError, load_mesh
from rig_lightning.io.rignet import write_rig_info
from rig_lightning.model import RigAnything, Skeleton
from rig_lightning.rig import Frame, Rig, RigError
from rig_lightning.viz import figure_to_png, skeleton_figure

MESH_SUFFIXES = (".obj", ".glb", ".gltf", ".ply", ".stl", ".off")
SKIN_CHUNK = 32768  # vertices per skinning call: bounds the (Q, d) query features in memory
INFLUENCES = 4  # weights kept per vertex (glTF's JOINTS_0/WEIGHTS_0)
NEIGHBOURS = 4  # surface samples blended per vertex with --skin_points
PREVIEW_VERTICES = 4000  # vertices drawn in the preview (evenly strided)
SUMMARY_FILE = "summary.json"
FORMATS = {"glb": ("glb",), "fbx": ("fbx",), "all": ("glb", "fbx")}  # --format -> rigged files written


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


# ---------------------------------------------------------------------------------------------
# The steps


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


def generate_skeleton(model: RigAnything, vertices: np.ndarray, faces: np.ndarray,
                      options: RigOptions) -> tuple[Skeleton, np.ndarray, np.ndarray]:
    """Sample the surface of a mesh (model input frame) and generate the best of
    `options.samples` skeletons. Returns the skeleton, the points and their normals (L, 3)."""
    num_points = options.points or model.config.num_points
    points, normals, _ = sample_surface(vertices, faces, None, num_points, np.random.default_rng(options.seed))
    generator = torch.Generator().manual_seed(options.seed)
    (skeleton,) = model.generate(
        torch.from_numpy(points)[None], torch.from_numpy(normals)[None],
        max_joints=options.max_joints, min_joints=options.min_joints, temperature=options.temperature,
        pointer_temperature=options.pointer_temperature, num_samples=options.samples, generator=generator,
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


def skin_vertices(model: RigAnything, points: np.ndarray | torch.Tensor, normals: np.ndarray | torch.Tensor,
                  skeleton: Skeleton, vertices: np.ndarray | torch.Tensor, vertex_normal: np.ndarray | torch.Tensor,
                  influences: int | None = INFLUENCES, chunk: int = SKIN_CHUNK) -> np.ndarray:
    """Skin weights (V, K) float32 of every vertex over the skeleton's joints (model input frame):
    (L, 3) points and normals, (V, 3) vertices and vertex normals, each vertex a query of the
    network. `influences`: see `keep_largest`. Vertices go through the network `chunk` at a time."""
    as_tensor = torch.as_tensor
    cloud, cloud_normals = as_tensor(points)[None], as_tensor(normals)[None]
    vertices, vertex_normal = as_tensor(vertices), as_tensor(vertex_normal)
    weights = np.zeros((len(vertices), len(skeleton.joints)), np.float32)
    for start in range(0, len(vertices), chunk):
        part = slice(start, start + chunk)
        (dense,) = model.skinning(cloud, cloud_normals, [skeleton], query=[vertices[part]],
                                  query_normals=[vertex_normal[part]])  # (Q, K)
        weights[part] = keep_largest(dense.numpy(), influences)
    return weights


def blend_nearest(anchors: np.ndarray, anchor_weights: np.ndarray, vertices: np.ndarray,
                  chunk: int = SKIN_CHUNK) -> np.ndarray:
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


def skin_mesh(model: RigAnything, points: np.ndarray, normals: np.ndarray, skeleton: Skeleton,
              vertices: np.ndarray, faces: np.ndarray, options: RigOptions) -> tuple[np.ndarray, np.ndarray]:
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


def write_outputs(out: Path, name: str, vertices: np.ndarray, faces: np.ndarray, rig: Rig,
                  normals: np.ndarray, formats: tuple[str, ...] = ("glb",),
                  fbx_preset: str = "blender") -> dict[str, str]:
    """Write `<name>.glb` and/or `<name>.fbx` (`formats`), `<name>_rig.txt` and `<name>.png` into
    `out`; returns their paths."""
    paths = {kind: out / f"{name}.{kind}" for kind in formats}
    paths |= {"rig_txt": out / f"{name}_rig.txt", "png": out / f"{name}.png"}
    glb = out / f"{name}.glb"  # the FBX is made from it
    write_gltf(glb, vertices, faces, rig, normals=normals)
    if "fbx" in formats:
        blender.write_fbx(glb, paths["fbx"], fbx_preset)
        if "glb" not in formats:
            glb.unlink()
    write_rig_info(paths["rig_txt"], rig)
    shown = vertices[:: max(1, len(vertices) // PREVIEW_VERTICES)]
    figure = skeleton_figure([shown], [{"predicted": (rig.joints, rig.parents)}],
                             titles=[f"{name}: {rig.num_joints} joints"])
    figure_to_png(figure, paths["png"])
    return {kind: str(path) for kind, path in paths.items()}


def rig_file(model: RigAnything, path: Path, out: Path, name: str, options: RigOptions,
             formats: tuple[str, ...] = ("glb",), fbx_preset: str = "blender") -> dict:
    """Rig one mesh file and write its outputs; returns its `summary.json` entry (joints,
    vertices, faces, score, seconds per stage, outputs). Raises on bad input."""
    clock = _Clock()
    vertices, faces = load_mesh(path)
    frame = Frame.of(vertices)
    unit = frame.to_unit(vertices)
    clock.lap("load")
    skeleton, points, normals = generate_skeleton(model, unit, faces, options)
    clock.lap("generate")
    weights, normal = skin_mesh(model, points, normals, skeleton, unit, faces, options)
    clock.lap("skin")
    joints = frame.from_unit(skeleton.joints.numpy())
    rig = Rig(joints, skeleton.parents.numpy(), weights=weights)
    outputs = write_outputs(out, name, vertices, faces, rig, normal, formats, fbx_preset)
    clock.lap("write")
    return {
        "joints": rig.num_joints, "vertices": len(vertices), "faces": len(faces),
        "score": skeleton.score, "seconds": clock.total(), "stage_seconds": clock.laps, "outputs": outputs,
    }


class _Clock:
    """Seconds per named stage."""

    def __init__(self):
        self.laps: dict[str, float] = {}
        self._last = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.laps[name] = round(now - self._last, 4)
        self._last = now

    def total(self) -> float:
        return round(sum(self.laps.values()), 4)


# ---------------------------------------------------------------------------------------------
# Inputs


def find_inputs(inputs: list[str | Path], out: Path) -> list[Path]:
    """The mesh files to rig: files as given (in order), folders searched recursively for
    MESH_SUFFIXES (sorted), leaving out anything inside `out` (earlier outputs)."""
    out = out.resolve()
    found: list[Path] = []
    for item in map(Path, inputs):
        if item.is_dir():
            found += sorted(
                p for p in item.rglob("*")
                if p.suffix.lower() in MESH_SUFFIXES and p.is_file() and out not in p.resolve().parents
            )
        else:
            found.append(item)  # a missing file is reported with the other bad inputs
    return found


def output_names(paths: list[Path]) -> list[str]:
    """One output name per input: its file stem, with `-2`, `-3`, ... added to repeats."""
    return unique_names([path.stem for path in paths], separator="-")


def describe_error(path: Path, error: Exception) -> str:
    """One line naming the file and what is wrong with it."""
    if isinstance(error, RigFileError):
        return str(error)  # already `path: reason`
    if isinstance(error, (RigError, ValueError)):
        return f"{path}: {error}"
    if isinstance(error, MemoryError):
        return f"{path}: out of memory"
    return f"{path}: unexpected error ({type(error).__name__}: {error})"


# ---------------------------------------------------------------------------------------------
# The command


def rig(inputs: list[str], out: str | Path, model: str | None = None, samples: int | None = None, seed: int = 0,
        temperature: float | None = None, pointer_temperature: float | None = None,
        max_joints: int = 64, min_joints: int = 0,
        points: int | None = None, skin_points: int = 2048, format: Literal["glb", "fbx", "all"] = "glb",
        fbx_preset: Literal["blender", "unity", "unreal"] = "blender") -> int:
    """Rig meshes: per input a rigged OUT/<name>.glb (or .fbx), <name>_rig.txt and <name>.png.

    One OUT/summary.json records the run: the settings, and per input its outputs or its error.

    Args:
        inputs: mesh files (.obj .glb .gltf .ply .stl .off) or folders of them (searched recursively).
        out: the output folder (created if needed).
        model: an exported model folder or a .ckpt; default: the model shipped in the package.
        samples: candidate skeletons per mesh; the one with the highest mean log-probability of
            its choices (`Skeleton.score`) is kept. Default: the model's (generation.json), else 4.
        seed: seeds the surface sampling and the generation of every mesh alike.
        temperature: noise scale of the joint diffusion sampler. Default: the model's, else 1.0.
        pointer_temperature: divisor of the joint pointer's logits (0: its most likely point).
            Default: the model's, else the temperature.
        max_joints: most joints per skeleton (capped at the model's limit).
        min_joints: fewest joints per skeleton (the stop is not allowed before).
        points: surface samples fed to the network; default: the model's num_points.
        skin_points: N: a mesh of more than N vertices gets weights from the network at N
            surface samples, and each vertex blends its 4 nearest samples (the time no longer
            grows with the vertex count); smaller meshes, and every mesh with 0, have each
            vertex queried.
        format: the rigged files written: glb, fbx (through Blender: the [blender] extra), or all.
        fbx_preset: the FBX export options: blender, unity or unreal (docs/downstream.md).

    Returns the exit code: 0 when at least one mesh was rigged, 1 when none was.
    """
    from tqdm import tqdm

    if (samples is not None and samples < 1) or (points is not None and points < 1) or skin_points < 0:
        raise ModelError("--samples and --points must be at least 1, --skin_points at least 0")
    if any(t is not None and t < 0 for t in (temperature, pointer_temperature)):
        raise ModelError("--temperature and --pointer_temperature must be at least 0")
    if format not in FORMATS or fbx_preset not in blender.FBX_PRESETS:
        raise ModelError(f"--format is one of {', '.join(FORMATS)}, "
                         f"--fbx_preset one of {', '.join(blender.FBX_PRESETS)}")
    formats = FORMATS[format]
    if "fbx" in formats and importlib.util.find_spec("bpy") is None:
        raise ModelError(f"--format {format} writes FBX through Blender, which needs bpy: {blender.INSTALL}")
    model_path = resolve_model_path(model)
    network = load_model(model_path)
    generation = generation_of(network).overridden(temperature, pointer_temperature, samples, RigOptions.samples)
    options = RigOptions(generation.num_samples, seed, generation.temperature, generation.pointer_temperature,
                         max_joints, min_joints, points, skin_points)
    limit = network.config.max_joints
    if not 0 <= min_joints <= max_joints or max_joints < 1 or min_joints > limit:
        raise ModelError(f"need 0 <= --min_joints <= --max_joints, --max_joints >= 1 and --min_joints <= "
                         f"{limit} (the model's limit); got {min_joints} and {max_joints}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = find_inputs(inputs, out)
    entries = []
    with torch.inference_mode():
        for path, name in tqdm(list(zip(paths, output_names(paths))), desc="rig", unit="mesh", file=sys.stderr):
            entry = {"input": str(path), "name": name}
            try:
                entry |= rig_file(network, path, out, name, options, formats, fbx_preset)
            except Exception as error:  # noqa: BLE001 - a bad input is recorded, the run goes on
                entry["error"] = describe_error(path, error)
                tqdm.write(f"rig-lightning rig: {entry['error']}", file=sys.stderr)
            entries.append(entry)
    rigged = sum("error" not in e for e in entries)
    settings = asdict(options) | {"format": format, "fbx_preset": fbx_preset}
    summary = {"model": str(model_path), "settings": settings, "rigged": rigged,
               "failed": len(entries) - rigged, "inputs": entries}
    (out / SUMMARY_FILE).write_text(json.dumps(summary, indent=2) + "\n")
    if not paths:
        print(f"rig-lightning rig: no mesh file found in {' '.join(map(str, inputs))}", file=sys.stderr)
    print(f"rigged {rigged} of {len(entries)} meshes -> {out} (see {out / SUMMARY_FILE})", file=sys.stderr)
    return 0 if rigged else 1
