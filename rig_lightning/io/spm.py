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
  floats: its inverse bind matrix), i16 parents, and u16 frame count with frames (u16 frame and a
  local location/rotation/scale per joint).

The vertices are stored posed as in the bind frame (the engine's legacy path takes them back to
the bind space through the inverse of that pose), so the joints are read in the same pose: each
joint's world position at the bind frame, from the frames' local transforms (interpolated
between the frames around it, location and scale linearly, rotation by slerp, as the engine does)
composed along its parents. Vertex joint indices count the used joints of all armatures in
order. A vertex whose first index is -1 or first weight 0 is not skinned (the engine leaves it in
place); such vertices are left out (`skinned.drop_unskinned`).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rig_lightning.io.gltf import unique_names
from rig_lightning.io.mesh import RigFileError, RiggedMesh, check_mesh, settle_weight_sums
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
    names, parents, positions, used = _armatures(read)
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
    joints = np.concatenate(positions)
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
    """Per armature: joint names, parents, world positions at the bind frame (K, 3), used-joint count."""
    count = read.one("u1")
    if count == 0:
        raise RigFileError(read.path, None, "a skinned SPM without armature")
    bind_frame = read.one("<u2")
    names, parents, positions, used = [], [], [], []
    for _ in range(count):
        num_used, num_joints = (int(x) for x in read.take("<u2", 2))
        if not 0 < num_used <= num_joints:
            raise RigFileError(read.path, None, f"an armature uses {num_used} of its {num_joints} joints")
        names.append([read.text() for _ in range(num_joints)])
        read.take("<f4", 10 * num_joints)  # inverse bind matrices: the pose the stored vertices are not in
        parent = read.take("<i2", num_joints).astype(np.int64)
        if ((parent < -1) | (parent >= num_joints)).any():
            raise RigFileError(read.path, None, "an armature has a parent index outside its joints")
        frames = []
        for _ in range(read.one("<u2")):
            frame = read.one("<u2")
            frames.append((frame, read.take("<f4", 10 * num_joints).reshape(-1, 10).astype(np.float64)))
        if not frames:
            raise RigFileError(read.path, None, "an armature without frames, so without the pose of its mesh")
        positions.append(_world(read.path, _pose_at(frames, bind_frame), parent)[:, :3, 3])
        parents.append(parent)
        used.append(num_used)
    return names, parents, positions, used


def _pose_at(frames: list[tuple[int, np.ndarray]], frame: int) -> np.ndarray:
    """Local transforms (K, 10) at `frame`: the nearest end frame outside the animation, else
    interpolated between the frames around it."""
    if frame <= frames[0][0]:
        return frames[0][1]
    if frame >= frames[-1][0]:
        return frames[-1][1]
    after = next(k for k, (index, _) in enumerate(frames) if index > frame)
    (start, a), (end, b) = frames[after - 1], frames[after]
    t = (frame - start) / (end - start)
    qa, qb = _unit(a[:, 3:7]), _unit(b[:, 3:7])
    qb = np.where((qa * qb).sum(1, keepdims=True) < 0, -qb, qb)  # the short way round
    angle = np.arccos(np.clip((qa * qb).sum(1, keepdims=True), -1, 1))
    sin = np.sin(angle)
    safe = np.where(sin > 1e-6, sin, 1)
    slerp = (np.sin((1 - t) * angle) * qa + np.sin(t * angle) * qb) / safe
    q = np.where(sin > 1e-6, slerp, (1 - t) * qa + t * qb)
    return np.concatenate([(1 - t) * a[:, :3] + t * b[:, :3], q, (1 - t) * a[:, 7:] + t * b[:, 7:]], axis=1)


def _world(path, local: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """World matrices (K, 4, 4) of local transforms composed along the parents."""
    matrices = _matrices(local)
    world = np.full_like(matrices, np.nan)
    for joint in range(len(parents)):
        chain, node = [], joint
        while node >= 0 and np.isnan(world[node, 0, 0]):
            chain.append(node)
            node = int(parents[node])
            if len(chain) > len(parents):
                raise RigFileError(path, None, f"joint {joint}'s parents form a cycle")
        above = np.eye(4) if node < 0 else world[node]
        for node in reversed(chain):
            above = world[node] = above @ matrices[node]
    return world


def _unit(quaternions: np.ndarray) -> np.ndarray:
    norm = np.linalg.norm(quaternions, axis=1, keepdims=True)
    return np.where(norm > 0, quaternions / np.where(norm > 0, norm, 1), [0, 0, 0, 1])


def _matrices(lrs: np.ndarray) -> np.ndarray:
    """4x4 matrices translation * rotation * scale from rows (location 3, quaternion x y z w, scale 3)."""
    location, scale = lrs[:, :3], lrs[:, 7:]
    x, y, z, w = _unit(lrs[:, 3:7]).T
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
