"""MuJoCo skins (`.skn`) with the bone hierarchy of the MJCF model that uses them.

A `.skn` file is little-endian: int32 vertex, texture-coordinate, face and bone counts; vertex
positions (3 floats each), texture coordinates (2 floats each), faces (3 int32 each); then per
bone: its name (40 bytes, NUL-padded; the name of a body of the model), its bind position (3
floats) and quaternion (4), and the vertices it moves (int32 count, that many int32 vertex ids,
then as many float weights). Vertices and bind positions are in one frame, so a bone's joint is
its bind position.

The skin holds no hierarchy: a bone's parent is the nearest enclosing `<body>` of the MJCF file
(an `.xml` beside the skin whose `<skin file=...>` names it) that is also a bone.

MuJoCo's frame is z-up; vertices and joints are turned into the y-up frame of glTF and the other
readers, (x, y, z) -> (x, z, -y): a quarter turn about x, no mirroring.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path, PureWindowsPath

import numpy as np

from rig_lightning.io.mesh import RigFileError, RiggedMesh, check_mesh, settle_weight_sums
from rig_lightning.io.skinned import BinaryReader, skinned_rig

NAME_BYTES = 40


def read_mujoco_skin(path: str | Path, *, renormalize_tolerance: float = 0.0) -> RiggedMesh:
    """The rigged mesh of a MuJoCo `.skn` skin; RigFileError for a broken file, a bone that is
    no body of the model, or no MJCF model beside it that uses the skin."""
    path = Path(path)
    try:
        read = BinaryReader(path, path.read_bytes())
    except OSError as error:
        raise RigFileError(path, None, f"cannot read the file ({error.strerror})") from None
    num_vertices, num_uvs, num_faces, num_bones = (int(x) for x in read.take("<i4", 4))
    if min(num_vertices, num_uvs, num_faces, num_bones) < 0:
        raise RigFileError(path, None, "a negative count in the header")
    vertices = _y_up(read.take("<f4", 3 * num_vertices).reshape(-1, 3))
    read.take("<f4", 2 * num_uvs)
    faces = read.take("<i4", 3 * num_faces).reshape(-1, 3).astype(np.int32)
    check_mesh(vertices, faces, path)
    names, joints = [], []
    weights = np.zeros((num_vertices, num_bones), np.float64)
    for bone in range(num_bones):
        names.append(bytes(read.take("S1", NAME_BYTES)).split(b"\0")[0].decode("utf-8", "replace"))
        joints.append(read.take("<f4", 3))
        read.take("<f4", 4)  # bind quaternion: orientation, not needed for the joint position
        count = read.one("<i4")
        ids, influence = read.take("<i4", count), read.take("<f4", count)
        if count and (ids.min() < 0 or ids.max() >= num_vertices):
            raise RigFileError(path, None, f"bone {names[-1]!r} moves a vertex outside 0..{num_vertices - 1}")
        if not np.isfinite(influence).all() or (influence < 0).any():
            raise RigFileError(path, None, f"bone {names[-1]!r} has a NaN, infinite or negative weight")
        np.add.at(weights[:, bone], ids, influence)
    if read.offset != len(read.data):
        raise RigFileError(path, None, f"{len(read.data) - read.offset} bytes left after the bones")
    if not num_bones:
        raise RigFileError(path, None, "no bones (not a rigged asset)")
    parents = _bone_parents(path, names)
    notes: list[str] = []
    weights = settle_weight_sums(weights, path, renormalize_tolerance, notes)
    rig = skinned_rig(path, _y_up(np.asarray(joints).reshape(-1, 3)), parents, names, weights, notes)
    return RiggedMesh(vertices, faces, rig, notes)


def _y_up(points: np.ndarray) -> np.ndarray:
    """z-up points in the y-up frame: (x, y, z) -> (x, z, -y)."""
    return np.stack([points[:, 0], points[:, 2], -points[:, 1]], axis=1).astype(np.float32)


def model_of(path: Path) -> Path:
    """The MJCF file beside `path` whose `<skin file=...>` names it."""
    for xml in sorted(path.parent.glob("*.xml")):
        try:
            root = ET.parse(xml).getroot()
        except (OSError, ET.ParseError):
            continue  # other XML beside the skin is not ours to judge
        for skin in root.iter("skin"):
            if PureWindowsPath(skin.get("file", "")).name == path.name:
                return xml
    raise RigFileError(path, None, "no MJCF model beside it uses this skin (its <skin file=...>)")


def _bone_parents(path: Path, names: list[str]) -> np.ndarray:
    """Each bone's parent: the nearest enclosing body of the model that is a bone (-1: none)."""
    xml = model_of(path)
    index = {name: k for k, name in enumerate(names)}
    if len(index) < len(names):
        raise RigFileError(path, None, "two bones have the same name")
    parents = np.full(len(names), -2)

    def visit(element: ET.Element, bone_above: int) -> None:
        for body in element.findall("body"):
            bone = index.get(body.get("name", ""), -1)
            if bone >= 0:
                parents[bone] = bone_above
            visit(body, bone if bone >= 0 else bone_above)

    for world in ET.parse(xml).getroot().iter("worldbody"):
        visit(world, -1)
    missing = [names[k] for k in np.flatnonzero(parents == -2)]
    if missing:
        raise RigFileError(path, None, f"bone {missing[0]!r} is no body of {xml.name}")
    return parents
