"""Writing skinned glTF 2.0 files (.glb, or .gltf with an embedded buffer).

A mesh with JOINTS_0/WEIGHTS_0 (top-4 influences, renormalised, float32), one node per joint
(translation relative to its parent, identity rotation, so the node rest pose is the bind pose),
and a skin with inverse bind matrices, which Blender imports as an armature with vertex groups.
`rig_lightning.io.gltf.read_gltf` reads these files back.
"""

from __future__ import annotations

import base64
from pathlib import Path

import numpy as np
import pygltflib

from rig_lightning.io.gltf import _DTYPES
from rig_lightning.io.mesh import check_mesh
from rig_lightning.rig import Rig, children_of


def top_influences(weights: np.ndarray, count: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """The `count` largest weights of each row, renormalised to sum 1: (joint ids (V, count)
    int64, weights (V, count) float32). Rows with fewer joints are padded with joint 0, weight 0."""
    weights = np.asarray(weights, np.float64)
    if weights.shape[1] < count:
        weights = np.pad(weights, ((0, 0), (0, count - weights.shape[1])))
    ids = np.argsort(-weights, axis=1, kind="stable")[:, :count]
    values = np.take_along_axis(weights, ids, axis=1)
    ids[values == 0] = 0  # padding and unused slots point at joint 0 with weight 0
    return ids, (values / values.sum(1, keepdims=True)).astype(np.float32)


class _Blob:
    """One binary buffer with 4-byte aligned buffer views and their accessors."""

    def __init__(self):
        self.data = bytearray()
        self.views: list[pygltflib.BufferView] = []
        self.accessors: list[pygltflib.Accessor] = []

    def add(self, array: np.ndarray, kind: str, component: int, target: int | None = None) -> int:
        """Append `array` as a new buffer view and accessor; return the accessor's index."""
        array = np.ascontiguousarray(array, _DTYPES[component])
        self.data += b"\0" * (-len(self.data) % 4)
        view = pygltflib.BufferView(
            buffer=0, byteOffset=len(self.data), byteLength=array.nbytes, target=target
        )
        self.views.append(view)
        self.data += array.tobytes()
        accessor = pygltflib.Accessor(
            bufferView=len(self.views) - 1, componentType=component, count=len(array), type=kind
        )
        if kind == "VEC3":  # the spec requires bounds for POSITION; they do no harm elsewhere
            accessor.min, accessor.max = array.min(0).tolist(), array.max(0).tolist()
        self.accessors.append(accessor)
        return len(self.accessors) - 1


def write_gltf(
    path: str | Path, vertices: np.ndarray, faces: np.ndarray, rig: Rig, normals: np.ndarray | None = None
) -> None:
    """Write a skinned mesh: `.glb` (binary) or `.gltf` (JSON with an embedded data-URI buffer).

    JOINTS_0/WEIGHTS_0 hold each vertex's 4 largest weights, renormalised, as float32. Joint nodes
    are in the rig's order, with translations relative to their parent and identity rotations, so
    the node rest pose is the bind pose.
    """
    path = Path(path)
    if path.suffix.lower() not in (".glb", ".gltf"):
        raise ValueError(f"{path}: the file name must end in .glb or .gltf")
    vertices = np.asarray(vertices, np.float32).reshape(-1, 3)
    faces = np.asarray(faces).reshape(-1, 3)
    check_mesh(vertices, faces, path)
    if rig.weights is None:
        raise ValueError("write_gltf needs a rig with skin weights")
    rig.validate(len(vertices))
    ids, values = top_influences(rig.weights)

    blob = _Blob()
    attributes = pygltflib.Attributes(
        POSITION=blob.add(vertices, "VEC3", 5126, pygltflib.ARRAY_BUFFER),
        JOINTS_0=blob.add(ids, "VEC4", 5123, pygltflib.ARRAY_BUFFER),
        WEIGHTS_0=blob.add(values, "VEC4", 5126, pygltflib.ARRAY_BUFFER),
    )
    if normals is not None:
        normals = np.asarray(normals, np.float32).reshape(-1, 3)
        attributes.NORMAL = blob.add(normals, "VEC3", 5126, pygltflib.ARRAY_BUFFER)
    indices = blob.add(faces.reshape(-1), "SCALAR", 5125, pygltflib.ELEMENT_ARRAY_BUFFER)
    inverse_bind = np.tile(np.eye(4, dtype=np.float32), (rig.num_joints, 1, 1))
    inverse_bind[:, :3, 3] = -rig.joints
    ibm = blob.add(inverse_bind.transpose(0, 2, 1).reshape(-1, 16), "MAT4", 5126)  # column-major

    children = children_of(rig.parents)
    local = rig.joints - np.where(rig.parents[:, None] < 0, 0.0, rig.joints[np.maximum(rig.parents, 0)])
    nodes = [
        pygltflib.Node(name=name, translation=[float(x) for x in offset], children=children[k] or None)
        for k, (name, offset) in enumerate(zip(rig.names, local))
    ]
    nodes.append(pygltflib.Node(name="mesh", mesh=0, skin=0))
    root = int(np.flatnonzero(rig.parents < 0)[0])
    blob.data += b"\0" * (-len(blob.data) % 4)
    buffer = pygltflib.Buffer(byteLength=len(blob.data))
    primitive = pygltflib.Primitive(attributes=attributes, indices=indices)
    joints = list(range(rig.num_joints))
    skin = pygltflib.Skin(name="armature", inverseBindMatrices=ibm, joints=joints, skeleton=root)
    gltf = pygltflib.GLTF2(
        asset=pygltflib.Asset(generator="rig_lightning", version="2.0"),
        scene=0,
        scenes=[pygltflib.Scene(nodes=[root, rig.num_joints])],
        nodes=nodes,
        meshes=[pygltflib.Mesh(name="mesh", primitives=[primitive])],
        skins=[skin],
        accessors=blob.accessors,
        bufferViews=blob.views,
        buffers=[buffer],
    )
    if path.suffix.lower() == ".glb":
        gltf.set_binary_blob(bytes(blob.data))
        gltf.save_binary(str(path))
    else:
        buffer.uri = "data:application/octet-stream;base64," + base64.b64encode(bytes(blob.data)).decode()
        gltf.save_json(str(path))
