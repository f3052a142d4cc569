"""SuperTuxKart SPM meshes (the game's own binary format), skinned ones only.

Layout (little-endian), as the game's loader reads it:

- `SP`, a byte whose high 5 bits are the version (1) and whose low bits are the kind (0 space
  partitioned, 1 skinned "SPMA", 2 static), a flags byte (bit 0 normals, 1 vertex colours,
  2 tangents), the bounding box (6 floats);
- u16 material count, each two texture names (u8 length + bytes);
- u16 object count, each: u16 buffer count, each buffer: u32 vertex count, u32 index count, u16
  material; per vertex: position (3 floats), a packed normal (4 bytes), a colour (1 byte, 3 more
  unless it is 128), UVs (4 bytes, 4 more for a second texture, 4 more for a tangent) when the
  material has a first texture, and for skinned meshes 4 joint indices (i16) and 4 weights
  (float16); then the indices (u16, or u8 when the buffer has at most 255 vertices);
- skinned meshes end with: u8 armature count, u16 bind frame, per armature: u16 joints used for
  skinning, u16 joints in all, names (u8 length + bytes), a location/rotation/scale per joint (10
  floats), i16 parents, and u16 frame count with frames (u16 frame + 10 floats per joint).

A joint's location/rotation/scale is its inverse bind matrix (the skinning matrix is the posed
joint's world matrix times it), so vertices are stored in the bind pose and a joint's bind
position is the translation of that matrix's inverse. Vertex joint indices count the used joints
of all armatures in order. A vertex whose first index is -1 or first weight 0 is not skinned
(the engine leaves it in place); such vertices are left out (`skinned.drop_unskinned`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rig_lightning.io.gltf import unique_names
from rig_lightning.io.mesh import RiggedMesh, RigFileError, check_mesh, settle_weight_sums
from rig_lightning.io.skinned import BinaryReader, drop_unskinned, skinned_rig

VERSION = 1
SKINNED, STATIC, PARTITIONED = 1, 2, 0


def read_spm(path: str | Path, *, renormalize_tolerance: float = 0.0) -> RiggedMesh:
    """The rigged mesh of a skinned SPM file; RigFileError for a static or broken one."""
    path = Path(path)
    try:
        read = BinaryReader(path, path.read_bytes())
    except OSError as error:
        raise RigFileError(path, None, f"cannot read the file ({error.strerror})") from None
    if bytes(read.take("S2")[0]) != b"SP":
        raise RigFileError(path, None, "not an SPM file (it does not start with 'SP')")
    kind = read.one("u1")
    if kind >> 3 != VERSION:
        raise RigFileError(path, None, f"SPM version {kind >> 3}; version {VERSION} is read")
    kind &= ~0x08
    if kind != SKINNED:
        what = "space-partitioned track mesh" if kind == PARTITIONED else "static mesh"
        raise RigFileError(path, None, f"no armature (a {what}, not a rigged asset)")
    flags = read.one("u1")
    read.take("<f4", 6)  # bounding box
    materials = [(read.text(), read.text()) for _ in range(read.one("<u2"))]
    vertices, faces, joint_ids, joint_weights = _buffers(read, flags, materials)
    names, parents, inverse_binds, used = _armatures(read)
    if read.offset != len(read.data):
        raise RigFileError(path, None, f"{len(read.data) - read.offset} bytes left after the armatures")

    # Vertex joint indices count used joints; map them to the index among all joints.
    offsets = np.cumsum([0] + [len(n) for n in names])[:-1]
    used_to_all = np.concatenate([offset + np.arange(count) for offset, count in zip(offsets, used)])
    valid = np.cumprod((joint_ids >= 0) & (joint_weights != 0), axis=1).astype(bool)
    if (joint_ids[valid] >= len(used_to_all)).any():
        vertex = int(np.flatnonzero((valid & (joint_ids >= len(used_to_all))).any(1))[0])
        raise RigFileError(
            path, None, f"vertex {vertex} names joint past the {len(used_to_all)} skinning joints"
        )
    all_names = unique_names([name for armature in names for name in armature])
    all_parents = np.concatenate([np.where(p < 0, -1, p + o) for p, o in zip(parents, offsets)])
    weights = np.zeros((len(vertices), len(all_names)), np.float64)
    rows = np.broadcast_to(np.arange(len(vertices))[:, None], valid.shape)
    np.add.at(weights, (rows[valid], used_to_all[joint_ids[valid]]), joint_weights[valid])

    notes: list[str] = []
    vertices, faces, weights = drop_unskinned(path, vertices, faces, weights, notes)
    weights = settle_weight_sums(weights, path, renormalize_tolerance, notes)
    inverse_binds = np.concatenate(inverse_binds)
    singular = np.flatnonzero(np.abs(np.linalg.det(inverse_binds)) < 1e-12)
    if len(singular):
        joint = all_names[singular[0]]
        raise RigFileError(path, None, f"joint {joint!r} has a singular bind matrix (scale 0)")
    joints = np.linalg.inv(inverse_binds)[:, :3, 3]
    rig = skinned_rig(path, joints, all_parents, all_names, weights, notes)
    return RiggedMesh(vertices, faces, rig, notes)


def _buffers(read: BinaryReader, flags: int, materials: list[tuple[str, str]]):
    """Vertices (V, 3), faces (F, 3) and per-vertex joint indices and weights (V, 4) of all buffers."""
    vertices, faces, joint_ids, joint_weights = [], [], [], []
    count = 0
    for _ in range(read.one("<u2")):
        for _ in range(read.one("<u2")):
            num_vertices, num_indices = (int(x) for x in read.take("<u4", 2))
            material = read.one("<u2")
            if material >= len(materials):
                raise RigFileError(read.path, None, f"a buffer uses material {material} of {len(materials)}")
            if num_vertices > 0xFFFF:
                reason = f"a buffer has {num_vertices} vertices, more than 16-bit indices reach"
                raise RigFileError(read.path, None, reason)
            first_texture, second_texture = (bool(name) for name in materials[material])
            for _ in range(num_vertices):  # colours make the vertex size vary, so one at a time
                vertices.append(read.take("<f4", 3))
                if flags & 1:
                    read.take("u1", 4)
                if flags & 2 and read.one("u1") != 128:
                    read.take("u1", 3)
                if first_texture:
                    read.take("u1", 4 * (1 + second_texture + bool(flags & 4)))
                joint_ids.append(read.take("<i2", 4))
                joint_weights.append(read.take("<f2", 4))
            index = read.take("<u2" if num_vertices > 255 else "u1", num_indices).astype(np.int64)
            if num_indices % 3 or (len(index) and index.max() >= num_vertices):
                raise RigFileError(read.path, None, "a buffer's indices are not triangles of its vertices")
            faces.append(index.reshape(-1, 3) + count)
            count += num_vertices
    if not vertices:
        raise RigFileError(read.path, None, "the mesh has no vertices")
    vertices_array = np.asarray(vertices, np.float32)
    faces_array = np.concatenate(faces).astype(np.int32)
    check_mesh(vertices_array, faces_array, read.path)
    return vertices_array, faces_array, np.asarray(joint_ids, np.int64), np.asarray(joint_weights, np.float64)


def _armatures(read: BinaryReader):
    """Per armature: joint names, parents, inverse bind matrices (K, 4, 4) and used-joint count."""
    count = read.one("u1")
    if count == 0:
        raise RigFileError(read.path, None, "a skinned SPM without armature")
    read.one("<u2")  # bind frame: the pose shown in game, not the bind pose
    names, parents, inverse_binds, used = [], [], [], []
    for _ in range(count):
        num_used, num_joints = (int(x) for x in read.take("<u2", 2))
        if not 0 < num_used <= num_joints:
            raise RigFileError(read.path, None, f"an armature uses {num_used} of its {num_joints} joints")
        names.append([read.text() for _ in range(num_joints)])
        inverse_binds.append(_matrices(read.take("<f4", 10 * num_joints).reshape(-1, 10)))
        parent = read.take("<i2", num_joints).astype(np.int64)
        if ((parent < -1) | (parent >= num_joints)).any():
            raise RigFileError(read.path, None, "an armature has a parent index outside its joints")
        parents.append(parent)
        used.append(num_used)
        for _ in range(read.one("<u2")):  # animation frames, not needed
            read.take("u1", 2 + 40 * num_joints)
    return names, parents, inverse_binds, used


def _matrices(lrs: np.ndarray) -> np.ndarray:
    """4x4 matrices translation * rotation * scale from rows (location 3, quaternion x y z w, scale 3)."""
    location, quaternion, scale = lrs[:, :3], lrs[:, 3:7], lrs[:, 7:]
    norm = np.linalg.norm(quaternion, axis=1, keepdims=True)
    x, y, z, w = (quaternion / np.where(norm > 0, norm, 1)).T
    rotation = np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )
    matrices = np.tile(np.eye(4), (len(lrs), 1, 1))
    matrices[:, :3, :3] = rotation * scale[:, None, :]
    matrices[:, :3, 3] = location
    return matrices
