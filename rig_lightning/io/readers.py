"""Single-file readers of rigged meshes, by file suffix.

`rig-data convert` finds its inputs by these suffixes and reads each with `read_rigged`. A reader
takes the file and the weight-sum tolerance (`mesh.settle_weight_sums`) and returns a
`RiggedMesh` or raises `RigFileError`. A format whose reader needs an optional package names it
in `needs`; without the package, `read_rigged` raises one `RigFileError` that says what to
install. RigNet's obj + rig_info pairs are read as pairs by `convert` itself, not from here.
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from . import assimp, blender
from .gltf import read_gltf
from .mesh import RigFileError, RiggedMesh
from .mujoco_skin import read_mujoco_skin
from .pmd import read_pmd
from .spm import read_spm

Reader = Callable[[Path, float], RiggedMesh]


@dataclass(frozen=True)
class Format:
    """A rigged-mesh format: its name (the report's `format`), file suffixes (lower case, with
    the dot), the reader, and the optional package it needs (None: always available) with the
    install hint shown when that package is missing."""

    name: str
    suffixes: tuple[str, ...]
    read: Reader
    needs: str | None = None
    install: str | None = None
    found: Callable[[], bool] | None = None  # how to tell `needs` is there; default: a module of that name

    def available(self) -> bool:
        if self.needs is None:
            return True
        if self.found is not None:
            return self.found()
        return importlib.util.find_spec(self.needs) is not None  # found, not imported (bpy is 1 GB)


def _read_gltf(path: Path, tolerance: float) -> RiggedMesh:
    return read_gltf(path, renormalize_tolerance=tolerance)


FORMATS: list[Format] = [
    Format("gltf", (".glb", ".gltf"), _read_gltf),
    Format("0ad-pmd", (".pmd",), lambda path, tolerance: read_pmd(path, renormalize_tolerance=tolerance)),
    Format("spm", (".spm",), lambda path, tolerance: read_spm(path, renormalize_tolerance=tolerance)),
    Format(
        "mujoco-skin",
        (".skn",),
        lambda path, tolerance: read_mujoco_skin(path, renormalize_tolerance=tolerance),
    ),
    Format("fbx", (".fbx",), blender.read_with_blender, "bpy", blender.INSTALL),
    Format("collada", (".dae",), blender.read_with_blender, "bpy", blender.INSTALL),
    Format("assimp", assimp.SUFFIXES, assimp.read_with_assimp, "assimp", assimp.INSTALL, assimp.found),
]


def format_of(path: str | Path) -> Format | None:
    """The format of a file by its suffix, the longest that matches (`.mesh.xml` before `.xml`);
    None: not a rigged-mesh format we know."""
    name = Path(path).name.lower()
    matches = [(len(s), f) for f in FORMATS for s in f.suffixes if name.endswith(s)]
    return max(matches, key=lambda match: match[0])[1] if matches else None


def read_rigged(path: str | Path, renormalize_tolerance: float = 0.0) -> RiggedMesh:
    """Read one rigged-mesh file with the reader of its format."""
    path = Path(path)
    fmt = format_of(path)
    if fmt is None:
        raise RigFileError(path, None, f"unknown format {path.suffix!r}")
    if not fmt.available():
        raise RigFileError(path, None, f"reading {fmt.name} needs {fmt.needs}: {fmt.install}")
    return fmt.read(path, renormalize_tolerance)
