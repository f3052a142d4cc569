"""`rig-lightning rig`: meshes in, rigged files out (docs/downstream.md).

For each input mesh:

1. load it (`io.mesh.load_mesh`: any trimesh-readable file; a rigged GLB's skin is ignored) and
   move it to the model input frame (`rig.Frame`: bounding box centred, longest side 1);
2. generate the best of `samples` skeletons from `points` surface samples
   (`inference.generate_skeleton`, with the model's generation settings unless told otherwise);
3. predict each vertex's 4 largest skin weights (`inference.skin_mesh`; `skin_points` bounds the
   network's queries of a large mesh);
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
from dataclasses import asdict
from pathlib import Path
from typing import Literal

import torch

from rig_lightning.inference import (
    RigOptions,
    generate_skeleton,
    generation_options,
    skin_mesh,
    write_outputs,
)
from rig_lightning.io import blender
from rig_lightning.io.gltf import unique_names
from rig_lightning.io.mesh import RigFileError, load_mesh
from rig_lightning.model import RigAnything
from rig_lightning.model_files import ModelError, load_model, resolve_model_path
from rig_lightning.rig import Frame, Rig, RigError

MESH_SUFFIXES = (".obj", ".glb", ".gltf", ".ply", ".stl", ".off")
SUMMARY_FILE = "summary.json"
FORMATS = {"glb": ("glb",), "fbx": ("fbx",), "all": ("glb", "fbx")}  # --format -> rigged files written


def rig_file(
    model: RigAnything,
    path: Path,
    out: Path,
    name: str,
    options: RigOptions,
    formats: tuple[str, ...] = ("glb",),
    fbx_preset: str = "blender",
) -> dict:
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
        "joints": rig.num_joints,
        "vertices": len(vertices),
        "faces": len(faces),
        "score": skeleton.score,
        "seconds": clock.total(),
        "stage_seconds": clock.laps,
        "outputs": outputs,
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
                p
                for p in item.rglob("*")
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


def rig(
    inputs: list[str],
    out: str | Path,
    model: str | None = None,
    samples: int | None = None,
    seed: int = 0,
    temperature: float | None = None,
    pointer_temperature: float | None = None,
    max_joints: int | None = None,
    min_joints: int = 0,
    points: int | None = None,
    skin_points: int = 2048,
    format: Literal["glb", "fbx", "all"] = "glb",
    fbx_preset: Literal["blender", "unity", "unreal"] = "blender",
) -> int:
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
        max_joints: most joints per skeleton; default: the model's limit.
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

    if (points is not None and points < 1) or skin_points < 0:
        raise ModelError("--points must be at least 1, --skin_points at least 0")
    if format not in FORMATS or fbx_preset not in blender.FBX_PRESETS:
        raise ModelError(
            f"--format is one of {', '.join(FORMATS)}, --fbx_preset one of {', '.join(blender.FBX_PRESETS)}"
        )
    formats = FORMATS[format]
    if "fbx" in formats and importlib.util.find_spec("bpy") is None:
        raise ModelError(f"--format {format} writes FBX through Blender, which needs bpy: {blender.INSTALL}")
    model_path = resolve_model_path(model)
    network = load_model(model_path)
    options = RigOptions(
        seed=seed,
        min_joints=min_joints,
        points=points,
        skin_points=skin_points,
        **generation_options(
            network, samples, temperature, pointer_temperature, max_joints, RigOptions.samples, min_joints
        ),
    )
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = find_inputs(inputs, out)
    entries = []
    with torch.inference_mode():
        for path, name in tqdm(
            list(zip(paths, output_names(paths))), desc="rig", unit="mesh", file=sys.stderr
        ):
            entry = {"input": str(path), "name": name}
            try:
                entry |= rig_file(network, path, out, name, options, formats, fbx_preset)
            except Exception as error:  # noqa: BLE001 - a bad input is recorded, the run goes on
                entry["error"] = describe_error(path, error)
                tqdm.write(f"rig-lightning rig: {entry['error']}", file=sys.stderr)
            entries.append(entry)
    rigged = sum("error" not in e for e in entries)
    settings = asdict(options) | {"format": format, "fbx_preset": fbx_preset}
    summary = {
        "model": str(model_path),
        "settings": settings,
        "rigged": rigged,
        "failed": len(entries) - rigged,
        "inputs": entries,
    }
    (out / SUMMARY_FILE).write_text(json.dumps(summary, indent=2) + "\n")
    if not paths:
        print(f"rig-lightning rig: no mesh file found in {' '.join(map(str, inputs))}", file=sys.stderr)
    print(f"rigged {rigged} of {len(entries)} meshes -> {out} (see {out / SUMMARY_FILE})", file=sys.stderr)
    return 0 if rigged else 1
