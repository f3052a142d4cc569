"""0 A.D. PMD models (the Pyrogenesis engine's mesh format) with the skeleton XML of their mod.

A PMD is little-endian: `PSMD`, version (1-4), the byte count of the rest; vertices (position and
normal in the bind pose, world space; UV pairs, one before version 4; up to 4 bone indices, 0xFF
for none, with float weights); triangles (u16 indices); one rest transform per bone (translation
and quaternion, world space); prop points from version 2 on (not read). The joint of a bone is the
translation of its rest transform.

A PMD names no bone and holds no hierarchy: bone i is bone i of one of the mod's standard
skeletons (`art/skeletons/*.xml`, `<standard_skeleton>` elements, bones numbered in the order
their `<bone>` elements open, parents from the nesting), which the game's converter used. The
file does not say which skeleton, so `read_pmd` takes the one with as many bones; when several
have that many, the ones whose file name or id shares a word with the model's file name, and of
those (or of all, when none does) the one whose bones are shortest in total (a wrong hierarchy
joins far-apart bones). A note names the skeleton and how it was chosen.
"""

from __future__ import annotations

import functools
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rig_lightning.io.mesh import RigFileError, RiggedMesh, check_mesh, settle_weight_sums
from rig_lightning.io.skinned import BinaryReader, skinned_rig

MAGIC = b"PSMD"
NO_BONE = 0xFF


@dataclass(frozen=True)
class StandardSkeleton:
    """One `<standard_skeleton>`: its id, the file it is in, bone names and parents in bone order."""

    id: str
    file: Path
    names: tuple[str, ...]
    parents: tuple[int, ...]


def read_pmd(path: str | Path, *, renormalize_tolerance: float = 0.0) -> RiggedMesh:
    """The rigged mesh of a 0 A.D. PMD file; its skeleton is taken from `art/skeletons` in the
    nearest folder above the file that has one. RigFileError for a static model (no bones), a
    broken file or a bone count no standard skeleton has."""
    path = Path(path)
    vertices, faces, bones, weights, rest = _parse(path)
    if not bones:
        raise RigFileError(path, None, "no bones (a static model, not a rigged asset)")
    notes: list[str] = []
    skeleton = _choose_skeleton(path, rest, notes)
    weights = settle_weight_sums(weights, path, renormalize_tolerance, notes)
    rig = skinned_rig(path, rest, skeleton.parents, list(skeleton.names), weights, notes)
    return RiggedMesh(vertices, faces, rig, notes)


def _parse(path: Path):
    """Vertices (V, 3), faces (F, 3), bone count, dense weights (V, bones), rest translations."""
    try:
        data = path.read_bytes()
    except OSError as error:
        raise RigFileError(path, None, f"cannot read the file ({error.strerror})") from None
    if data[:4] != MAGIC:
        raise RigFileError(path, None, f"not a 0 A.D. PMD (starts with {data[:4]!r}, not {MAGIC!r})")
    read = BinaryReader(path, data)
    read.take("S4")
    version, size = (int(x) for x in read.take("<u4", 2))
    if not 1 <= version <= 4:
        raise RigFileError(path, None, f"PMD version {version}; versions 1 to 4 are read")
    if size != len(data) - 12:
        raise RigFileError(
            path, None, f"the header gives {size} bytes after it, the file has {len(data) - 12}"
        )
    num_vertices = int(read.take("<u4")[0])
    num_uvs = int(read.take("<u4")[0]) if version >= 4 else 1
    vertex = np.dtype(
        [
            ("position", "<f4", 3),
            ("normal", "<f4", 3),
            ("uv", "<f4", (num_uvs, 2)),
            ("bones", "u1", 4),
            ("weights", "<f4", 4),
        ]
    )
    rows = read.take(vertex, num_vertices)
    faces = read.take("<u2", 3 * int(read.take("<u4")[0])).reshape(-1, 3).astype(np.int32)
    num_bones = int(read.take("<u4")[0])
    rest = read.take("<f4", 7 * num_bones).reshape(-1, 7)[:, :3].astype(np.float32)  # translation, quaternion
    vertices = rows["position"].astype(np.float32)
    check_mesh(vertices, faces, path)
    weights = np.zeros((num_vertices, num_bones), np.float64)
    bones, influence = rows["bones"].astype(np.int64), rows["weights"].astype(np.float64)
    used = bones != NO_BONE
    if num_bones and (bones[used] >= num_bones).any():
        vertex_id = int(np.flatnonzero((used & (bones >= num_bones)).any(1))[0])
        raise RigFileError(path, None, f"vertex {vertex_id} names a bone past the {num_bones} bones")
    if not np.isfinite(influence).all() or (influence[used] < 0).any():
        raise RigFileError(path, None, "skin weights contain NaN, infinity or negative values")
    vertex_ids = np.repeat(np.arange(num_vertices), 4).reshape(-1, 4)
    if num_bones:
        np.add.at(weights, (vertex_ids[used], bones[used]), influence[used])
    return vertices, faces, num_bones, weights, rest


# ---------------------------------------------------------------------------------------------
# Skeletons


def skeleton_folder(path: Path) -> Path | None:
    """`art/skeletons` in the nearest folder above `path` that has one."""
    for folder in path.resolve().parents:
        if (folder / "art" / "skeletons").is_dir():
            return folder / "art" / "skeletons"
    return None


@functools.lru_cache(maxsize=8)
def standard_skeletons(folder: Path) -> tuple[StandardSkeleton, ...]:
    """Every `<standard_skeleton>` of the XML files in `folder`, in file order."""
    found = []
    for file in sorted(folder.glob("*.xml")):
        try:
            root = ET.parse(file).getroot()
        except (OSError, ET.ParseError) as error:
            raise RigFileError(file, None, f"not a readable skeleton XML ({error})") from None
        for element in root.iter("standard_skeleton"):
            names: list[str] = []
            parents: list[int] = []
            _add_bones(element, -1, names, parents)
            found.append(StandardSkeleton(element.get("id", "?"), file, tuple(names), tuple(parents)))
    return tuple(found)


def _add_bones(element: ET.Element, parent: int, names: list[str], parents: list[int]) -> None:
    for bone in element.findall("bone"):  # depth first, in the order the elements open
        names.append(bone.get("name", f"bone_{len(names)}"))
        parents.append(parent)
        _add_bones(bone, len(names) - 1, names, parents)


def _words(text: str) -> set[str]:
    return {word for word in re.split(r"[^a-z]+", text.lower()) if len(word) >= 3}


def _bone_length(skeleton: StandardSkeleton, rest: np.ndarray) -> float:
    parents = np.asarray(skeleton.parents)
    child = np.flatnonzero(parents >= 0)
    return float(np.linalg.norm(rest[child] - rest[parents[child]], axis=1).sum())


def _choose_skeleton(path: Path, rest: np.ndarray, notes: list[str]) -> StandardSkeleton:
    folder = skeleton_folder(path)
    if folder is None:
        raise RigFileError(path, None, "no art/skeletons folder above it (a PMD's bone hierarchy is there)")
    by_shape: dict[tuple, StandardSkeleton] = {}
    for skeleton in standard_skeletons(folder):
        if len(skeleton.names) == len(rest):  # the same bones in several files count once
            by_shape.setdefault((skeleton.names, skeleton.parents), skeleton)
    candidates = list(by_shape.values())
    if not candidates:
        raise RigFileError(
            path, None, f"{len(rest)} bones, and no standard skeleton in {folder} has {len(rest)}"
        )
    chosen, how = candidates[0], "the only one"
    if len(candidates) > 1:
        model = _words(path.name.split(".")[0])
        named = [s for s in candidates if model & (_words(s.file.stem) | _words(s.id))]
        pool = named or candidates
        chosen = min(pool, key=lambda s: _bone_length(s, rest))
        how = (
            f"of {len(candidates)}, {'the one named like the model' if len(named) == 1 else 'the shortest'}"
            + (f" of {len(pool)} named like the model" if len(named) > 1 else "")
        )
    notes.append(f"bones of standard skeleton {chosen.id!r} ({chosen.file.name}, {len(rest)} bones; {how})")
    return chosen
