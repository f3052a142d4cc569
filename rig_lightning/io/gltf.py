"""Reading glTF 2.0 skins (.gltf with embedded or external buffers, .glb); `gltf_writer` writes them.

`read_gltf` follows the glTF 2.0 spec:
- Bind-pose joint positions are the translations of the inverses of the skin's inverse bind
  matrices, not the nodes' rest transforms (real files often differ a lot).
- Skinned meshes are in bind space (the spec ignores their node's transform); every primitive of
  every skinned mesh node is merged into one vertex/face array. A mesh without a skin whose node
  lies under a joint node is a rigid part: it moves with that joint (weight 1) and is placed in
  the bind pose. Other meshes without a skin (static props) are left out, with a note.
- JOINTS_n/WEIGHTS_n sets (float, or normalized unsigned byte/short), sparse accessors, indexed or
  unindexed triangles, strips and fans.
- A joint's parent is its nearest ancestor node that is also a joint (of any skin used).
- Helper bones (no weight on themselves or any descendant joint) are pruned. If more than one root
  remains, each carrying weight, they are joined under their nearest common ancestor node, which
  becomes a joint (with a note); without one the file is rejected ("several roots").
- Weight rows off 1 are handled by `mesh.settle_weight_sums`.
"""

from __future__ import annotations

import base64
import urllib.parse
import warnings
from pathlib import Path

import numpy as np
import pygltflib
from trimesh.transformations import quaternion_matrix

from rig_lightning.io.mesh import RigFileError, RiggedMesh, check_mesh, settle_weight_sums
from rig_lightning.rig import Rig, RigError

_DTYPES = {5120: "<i1", 5121: "<u1", 5122: "<i2", 5123: "<u2", 5125: "<u4", 5126: "<f4"}
_SIZES = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_NORMALIZERS = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}
_UNDECODED = ("KHR_draco_mesh_compression", "EXT_meshopt_compression")
_TRIANGLES, _STRIP, _FAN = 4, 5, 6


class _File:
    """A parsed glTF with its buffers; every look-up raises RigFileError for dangling references."""

    def __init__(self, path: Path):
        self.path = path
        if not path.is_file():
            raise RigFileError(path, None, "no such file")
        try:
            with warnings.catch_warnings():  # pygltflib warns instead of raising for some damage
                warnings.simplefilter("ignore")
                self.gltf = pygltflib.GLTF2.load(str(path))
        except Exception as error:  # json, struct, unicode and dataclass errors all mean "unreadable"
            raise RigFileError(
                path, None, f"not a readable glTF/GLB file ({type(error).__name__}: {error})"
            ) from None
        if self.gltf is None:
            raise RigFileError(path, None, "not a readable GLB file (no JSON chunk; truncated?)")
        for name in _UNDECODED:
            if name in (self.gltf.extensionsRequired or []):
                raise RigFileError(path, None, f"uses {name}, which this reader does not decode")
        self.buffers = [self._buffer(i, buffer) for i, buffer in enumerate(self.gltf.buffers or [])]

    def fail(self, reason: str) -> RigFileError:
        return RigFileError(self.path, None, reason)

    def item(self, kind: str, index: int | None):
        items = getattr(self.gltf, kind) or []
        if index is None or not 0 <= index < len(items):
            raise self.fail(f"refers to {kind}[{index}], which does not exist")
        return items[index]

    def _buffer(self, index: int, buffer) -> bytes:
        uri = buffer.uri
        if uri is None:
            data = self.gltf.binary_blob() or b""
        elif uri.startswith("data:"):
            try:
                data = base64.b64decode(uri.split(",", 1)[1])
            except (IndexError, ValueError):
                raise self.fail(f"buffer {index} has a malformed data URI") from None
        else:
            file = self.path.parent / urllib.parse.unquote(uri)
            try:
                data = file.read_bytes()
            except OSError as error:
                raise self.fail(f"buffer {index}: cannot read {file} ({error.strerror})") from None
        if len(data) < (buffer.byteLength or 0):
            raise self.fail(f"buffer {index} has {len(data)} of its {buffer.byteLength} bytes (truncated?)")
        return data

    def _view(self, view_index, offset: int, component: int, size: int, count: int) -> np.ndarray:
        view = self.item("bufferViews", view_index)
        self.item("buffers", view.buffer)  # raises for a dangling reference
        data = self.buffers[view.buffer]
        if component not in _DTYPES:
            raise self.fail(f"unknown accessor componentType {component}")
        dtype = np.dtype(_DTYPES[component])
        element = dtype.itemsize * size
        stride = view.byteStride or element
        start = (view.byteOffset or 0) + offset
        end = start + stride * (count - 1) + element if count else start
        if end > (view.byteOffset or 0) + (view.byteLength or 0) or end > len(data):
            raise self.fail(f"an accessor reads past the end of bufferView {view_index} (truncated?)")
        return np.ndarray(
            (count, size), dtype, buffer=data, offset=start, strides=(stride, dtype.itemsize)
        ).copy()

    def accessor(self, index: int | None, dequantize: bool = False) -> np.ndarray:
        """Accessor `index` as a (count, components) array; normalized integers become floats
        (also when `dequantize`, for attributes the spec requires to be normalized)."""
        acc = self.item("accessors", index)
        if acc.type not in _SIZES:
            raise self.fail(f"accessor {index} has unknown type {acc.type!r}")
        size, count = _SIZES[acc.type], acc.count or 0
        if acc.bufferView is None:  # all zeros unless sparse (spec)
            data = np.zeros((count, size), _DTYPES.get(acc.componentType, "<f4"))
        else:
            data = self._view(acc.bufferView, acc.byteOffset or 0, acc.componentType, size, count)
        if acc.sparse is not None and acc.sparse.count:
            sparse = acc.sparse
            rows = self._view(
                sparse.indices.bufferView,
                sparse.indices.byteOffset or 0,
                sparse.indices.componentType,
                1,
                sparse.count,
            )[:, 0]
            if rows.max(initial=0) >= count:
                raise self.fail(f"sparse accessor {index} indexes past its {count} elements")
            data[rows] = self._view(
                sparse.values.bufferView, sparse.values.byteOffset or 0, acc.componentType, size, sparse.count
            )
        if (acc.normalized or dequantize) and acc.componentType in _NORMALIZERS:
            return np.maximum(data / _NORMALIZERS[acc.componentType], -1.0)
        return data


# ---------------------------------------------------------------------------------------------
# Node transforms


def _local_matrix(node) -> np.ndarray:
    """The node's local transform: its matrix, else translation @ rotation @ scale (spec)."""
    if node.matrix is not None:
        return np.asarray(node.matrix, np.float64).reshape(4, 4).T  # glTF is column-major
    x, y, z, w = node.rotation if node.rotation is not None else (0.0, 0.0, 0.0, 1.0)
    matrix = quaternion_matrix([w, x, y, z])  # normalises the quaternion
    matrix[:3, :3] *= np.asarray(node.scale if node.scale is not None else (1, 1, 1), np.float64)
    matrix[:3, 3] = node.translation if node.translation is not None else (0, 0, 0)
    return matrix


def _node_tree(file: _File) -> tuple[np.ndarray, np.ndarray]:
    """(parent node of every node or -1, world matrix of every node in the rest pose)."""
    nodes = file.gltf.nodes or []
    parent = np.full(len(nodes), -1, np.int64)
    for index, node in enumerate(nodes):
        for child in node.children or []:
            file.item("nodes", child)
            if parent[child] >= 0 or child == index:
                raise file.fail(f"node {child} has two parents or is its own child (not a tree)")
            parent[child] = index
    world = np.zeros((len(nodes), 4, 4))
    done = np.zeros(len(nodes), bool)
    stack = [int(i) for i in np.flatnonzero(parent < 0)]
    while stack:
        index = stack.pop()
        local = _local_matrix(nodes[index])
        world[index] = local if parent[index] < 0 else world[parent[index]] @ local
        done[index] = True
        stack.extend(nodes[index].children or [])
    if not done.all():
        raise file.fail(f"node {int(np.flatnonzero(~done)[0])} is on a cycle of the node hierarchy")
    return parent, world


def _nearest_joint(node: int, parent: np.ndarray, column: dict[int, int], include_self: bool) -> int:
    """Column of the nearest joint among `node` (if `include_self`) and its ancestors, or -1."""
    node = node if include_self else int(parent[node])
    while node >= 0 and node not in column:
        node = int(parent[node])
    return column.get(node, -1)


# ---------------------------------------------------------------------------------------------
# Reading


def _triangles(file: _File, primitive, count: int, where: str) -> np.ndarray | None:
    mode = _TRIANGLES if primitive.mode is None else primitive.mode
    if mode not in (_TRIANGLES, _STRIP, _FAN):
        return None  # points and lines carry no surface
    ids = (
        np.arange(count)
        if primitive.indices is None
        else file.accessor(primitive.indices)[:, 0].astype(np.int64)
    )
    if len(ids) and (ids.min() < 0 or ids.max() >= count):
        raise file.fail(f"{where}: a triangle index points past the primitive's {count} vertices")
    if mode == _TRIANGLES:
        if len(ids) % 3:
            raise file.fail(f"{where}: {len(ids)} triangle indices, not a multiple of 3")
        return ids.reshape(-1, 3)
    if len(ids) < 3:
        return np.zeros((0, 3), np.int64)
    k = np.arange(len(ids) - 2)
    if mode == _FAN:
        return np.stack([np.full_like(k, ids[0]), ids[k + 1], ids[k + 2]], 1)
    odd = k % 2 == 1  # strips flip every other triangle to keep the winding
    return np.stack([ids[k + odd], ids[k + 1 - odd], ids[k + 2]], 1)


def _skin_weights(file: _File, attributes, count: int, skin_columns: np.ndarray, num_joints: int, where: str):
    weights = np.zeros((count, num_joints))
    rows = np.repeat(np.arange(count), 4)
    n = 0
    while getattr(attributes, f"JOINTS_{n}", None) is not None:
        joints = file.accessor(getattr(attributes, f"JOINTS_{n}")).astype(np.int64)
        values = file.accessor(getattr(attributes, f"WEIGHTS_{n}", None), dequantize=True).astype(np.float64)
        if joints.shape != (count, 4) or values.shape != (count, 4):
            raise file.fail(
                f"{where}: JOINTS_{n}/WEIGHTS_{n} do not hold 4 values for each of the {count} vertices"
            )
        used = values > 0
        if (joints[used] >= len(skin_columns)).any() or (joints[used] < 0).any():
            raise file.fail(f"{where}: JOINTS_{n} names a joint outside the skin's {len(skin_columns)}")
        np.add.at(weights, (rows[used.ravel()], skin_columns[joints[used]]), values[used])
        n += 1
    if n == 0:
        raise file.fail(f"{where}: a skinned primitive without JOINTS_0/WEIGHTS_0")
    return weights


def unique_names(names: list[str], separator: str = "_") -> list[str]:
    """The names, repeats made unique with `_2`, `_3`, ... (rig files refer to joints by name;
    `separator` replaces the underscore, e.g. for file names)."""
    taken: set[str] = set()
    unique = []
    for name in names:
        candidate, n = name, 1
        while candidate in taken:
            n += 1
            candidate = f"{name}{separator}{n}"
        taken.add(candidate)
        unique.append(candidate)
    return unique


def read_gltf(path: str | Path, *, renormalize_tolerance: float = 0.0) -> RiggedMesh:
    """The rigged mesh of a .gltf/.glb file (rules in the module docstring); RigFileError if the
    file is unreadable, has no skinned mesh, or breaks a rule. Weight rows off 1 by at most
    `renormalize_tolerance` are renormalised (with a note); the default is strict."""
    file = _File(Path(path))
    nodes = file.gltf.nodes or []
    parent, world = _node_tree(file)
    mesh_nodes = [i for i, node in enumerate(nodes) if node.mesh is not None]
    skins = sorted({nodes[i].skin for i in mesh_nodes if nodes[i].skin is not None})
    if not skins:
        raise file.fail("no skinned mesh (not a rigged asset)")
    notes: list[str] = []
    column, binds = _bind_poses(file, skins)
    vertices, faces, weights = _geometry(file, mesh_nodes, parent, world, column, binds, notes)
    weights = settle_weight_sums(weights, file.path, renormalize_tolerance, notes)

    joint_nodes = list(column)  # in column order
    joint_parents = np.asarray([_nearest_joint(n, parent, column, include_self=False) for n in joint_nodes])
    kept = np.flatnonzero(_weighted_or_above(joint_parents, weights))
    roots = [joint_nodes[k] for k in kept if joint_parents[k] < 0]
    if len(roots) > 1:  # join them under the nearest node above them all, made a joint
        ancestor = _common_ancestor(parent, roots)
        if ancestor < 0:
            names = ", ".join(repr(_node_name(nodes, n)) for n in roots)
            raise file.fail(f"several roots: {names} each carry skin weight, and no node holds them all")
        # placed like a rigid part: rest-pose world -> a root's local frame -> its bind pose
        bind = binds[column[roots[0]]] @ np.linalg.inv(world[roots[0]]) @ world[ancestor]
        column[ancestor], binds = len(joint_nodes), np.concatenate([binds, bind[None]])
        weights = np.concatenate([weights, np.zeros((len(weights), 1), weights.dtype)], 1)
        joint_nodes.append(ancestor)
        joint_parents = np.asarray(
            [_nearest_joint(n, parent, column, include_self=False) for n in joint_nodes]
        )
        kept = np.flatnonzero(_weighted_or_above(joint_parents, weights))  # the ancestor holds weighted roots
        notes.append(
            f"joined the roots {', '.join(repr(_node_name(nodes, n)) for n in roots)} under their common "
            f"ancestor node {_node_name(nodes, ancestor)!r}, added as a joint at its rest position"
        )
    if len(kept) < len(joint_nodes):
        pruned = [_node_name(nodes, n) for k, n in enumerate(joint_nodes) if k not in kept]
        more = ", ..." if len(pruned) > 8 else ""
        notes.append(f"pruned {len(pruned)} helper bones without skin weight: {', '.join(pruned[:8])}{more}")
    new_index = np.full(len(joint_nodes), -1)
    new_index[kept] = np.arange(len(kept))
    parents = np.where(joint_parents[kept] < 0, -1, new_index[joint_parents[kept]])  # kept: parents are kept
    names = unique_names([_node_name(nodes, joint_nodes[k]) for k in kept])
    rig = Rig(binds[kept, :3, 3], parents, names, weights[:, kept])
    try:
        rig.validate(len(vertices))
    except RigError as error:
        raise file.fail(str(error)) from None
    # The rest pose in bind space, as seen from the root: a transform shared by all joints (an
    # armature object's rotation, say) is not a difference.
    root = kept[parents < 0][0]
    to_bind = binds[root] @ np.linalg.inv(world[joint_nodes[root]])
    rest = np.einsum("ab,kb->ka", to_bind, world[[joint_nodes[k] for k in kept], :, 3])[:, :3]
    _note_rest_pose(rest, rig.joints, vertices, notes)
    return RiggedMesh(vertices, faces, rig, notes)


def _bind_poses(file: _File, skins: list[int]) -> tuple[dict[int, int], np.ndarray]:
    """The joints of the skins, as {node: column}, and their bind transforms (K, 4, 4): the
    inverses of the inverse bind matrices. A joint in several skins must bind alike in all."""
    column: dict[int, int] = {}
    binds: list[np.ndarray] = []
    for skin_index in skins:
        skin = file.item("skins", skin_index)
        if skin.inverseBindMatrices is None:
            raise file.fail(f"skin {skin_index} has no inverse bind matrices, so no bind pose")
        ibm = file.accessor(skin.inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1).astype(np.float64)
        if len(ibm) != len(skin.joints):
            raise file.fail(
                f"skin {skin_index}: {len(ibm)} inverse bind matrices for {len(skin.joints)} joints"
            )
        for node, matrix in zip(skin.joints, ibm):
            file.item("nodes", node)
            if not np.isfinite(matrix).all() or abs(np.linalg.det(matrix)) < 1e-12:
                raise file.fail(
                    f"skin {skin_index}: the inverse bind matrix of node {node} is not invertible"
                )
            bind = np.linalg.inv(matrix)
            if node not in column:
                column[node] = len(binds)
                binds.append(bind)
            elif not np.allclose(binds[column[node]][:3, 3], bind[:3, 3], rtol=1e-3, atol=1e-5):
                raise file.fail(f"skins disagree on the bind pose of joint node {node}")
    return column, np.asarray(binds).reshape(-1, 4, 4)


def _geometry(file, mesh_nodes, parent, world, column, binds, notes):
    """Vertices (float32), faces (int32) and dense weights (float64, columns as `column`) of all
    skinned meshes and rigid parts, in bind space."""
    nodes = file.gltf.nodes
    joint_nodes = list(column)
    vertices, faces, weights = [], [], []
    offset = 0
    for node_index in mesh_nodes:
        node = nodes[node_index]
        mesh = file.item("meshes", node.mesh)
        where = f"mesh {mesh.name or node.mesh!r}"
        if node.skin is not None:
            skin_columns = np.asarray([column[j] for j in file.item("skins", node.skin).joints], np.int64)
        else:
            rigid = _nearest_joint(node_index, parent, column, include_self=True)
            if rigid < 0:
                notes.append(f"left out {where}: it has no skin and is not under a joint")
                continue
            # rest-pose world -> the joint's local frame -> that joint's bind pose
            transform = binds[rigid] @ np.linalg.inv(world[joint_nodes[rigid]]) @ world[node_index]
        for primitive in mesh.primitives or []:
            positions = file.accessor(primitive.attributes.POSITION).astype(np.float64)
            triangles = _triangles(file, primitive, len(positions), where)
            if triangles is None:
                notes.append(f"left out a point/line primitive of {where}")
                continue
            if node.skin is not None:
                part = _skin_weights(
                    file, primitive.attributes, len(positions), skin_columns, len(column), where
                )
            else:
                positions = positions @ transform[:3, :3].T + transform[:3, 3]
                part = np.zeros((len(positions), len(column)))
                part[:, rigid] = 1.0
            vertices.append(positions)
            faces.append(triangles + offset)
            weights.append(part)
            offset += len(positions)
    if not vertices:
        raise file.fail("the mesh has no vertices")
    vertices, faces = np.concatenate(vertices).astype(np.float32), np.concatenate(faces)
    check_mesh(vertices, faces, file.path)
    return vertices, faces.astype(np.int32), np.concatenate(weights)


def _common_ancestor(parent: np.ndarray, nodes: list[int]) -> int:
    """The nearest node that is an ancestor of all `nodes` (not one of them), or -1."""

    def ancestors(node: int) -> list[int]:
        chain = []
        while parent[node] >= 0:
            node = int(parent[node])
            chain.append(node)
        return chain

    shared = set.intersection(*(set(ancestors(n)) for n in nodes[1:]))
    return next((a for a in ancestors(nodes[0]) if a in shared), -1)


def _node_name(nodes, index: int) -> str:
    return nodes[index].name or f"node_{index}"


def _weighted_or_above(parents: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Joints with skin weight or with a weighted descendant (the others are helper bones)."""
    keep = np.zeros(len(parents), bool)
    for joint in np.flatnonzero(weights.sum(0) > 0):
        while joint >= 0 and not keep[joint]:  # an already kept joint has its ancestors kept
            keep[joint] = True
            joint = parents[joint]
    return keep


def _note_rest_pose(rest: np.ndarray, bind: np.ndarray, vertices: np.ndarray, notes: list[str]) -> None:
    """Say when the nodes' rest pose is not the bind pose (more than 1% of the mesh size)."""
    extent = float((vertices.max(0) - vertices.min(0)).max())
    gap = float(np.linalg.norm(rest - bind, axis=1).max())
    if gap > 0.01 * extent:
        notes.append(
            f"the node rest pose differs from the bind pose by up to {gap:.4g} "
            f"({100 * gap / extent:.0f}% of the mesh size); joints use the bind pose"
        )


# ---------------------------------------------------------------------------------------------
# Writing
