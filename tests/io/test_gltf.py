"""glTF/GLB skins (rig_lightning/io/gltf.py): a realistic hand-built file, round trips, bad files."""

from pathlib import Path

import numpy as np
import pygltflib
import pytest
import trimesh

from rig_lightning.io.gltf import read_gltf
from rig_lightning.io.gltf_writer import top_influences, write_gltf
from rig_lightning.io.mesh import RigFileError
from rig_lightning.rig import Rig

FIXTURES = Path(__file__).parents[1] / "fixtures" / "khronos"
FLOAT, UBYTE, USHORT, UINT = 5126, 5121, 5123, 5125


class SceneBuilder:
    """A glTF document built accessor by accessor, saved as .glb, embedded .gltf or .gltf + .bin."""

    def __init__(self):
        self.blob = bytearray()
        self.gltf = pygltflib.GLTF2(
            asset=pygltflib.Asset(version="2.0"), scene=0, scenes=[pygltflib.Scene(nodes=[])]
        )

    def view(self, array: np.ndarray) -> int:
        self.blob += b"\0" * (-len(self.blob) % 4)
        self.gltf.bufferViews.append(
            pygltflib.BufferView(buffer=0, byteOffset=len(self.blob), byteLength=array.nbytes)
        )
        self.blob += array.tobytes()
        return len(self.gltf.bufferViews) - 1

    def accessor(self, array, component, kind, normalized=None, sparse=None) -> int:
        dtype = {FLOAT: "<f4", UBYTE: "u1", USHORT: "<u2", UINT: "<u4"}[component]
        array = np.ascontiguousarray(array, dtype)
        accessor = pygltflib.Accessor(
            bufferView=self.view(array),
            componentType=component,
            count=len(array),
            type=kind,
            normalized=normalized,
        )
        if kind == "VEC3" and component == FLOAT and len(array) and np.isfinite(array).all():
            accessor.min, accessor.max = array.min(0).tolist(), array.max(0).tolist()
        if sparse is not None:
            rows, values = sparse
            accessor.sparse = pygltflib.Sparse(
                count=len(rows),
                indices=pygltflib.AccessorSparseIndices(
                    bufferView=self.view(np.asarray(rows, "<u2")), componentType=USHORT
                ),
                values=pygltflib.AccessorSparseValues(
                    bufferView=self.view(np.ascontiguousarray(values, dtype))
                ),
            )
        self.gltf.accessors.append(accessor)
        return len(self.gltf.accessors) - 1

    def node(self, parent=None, **fields) -> int:
        self.gltf.nodes.append(pygltflib.Node(**fields))
        index = len(self.gltf.nodes) - 1
        if parent is None:
            self.gltf.scenes[0].nodes.append(index)
        else:
            self.gltf.nodes[parent].children.append(index)
        return index

    def mesh(self, *primitives) -> int:
        self.gltf.meshes.append(pygltflib.Mesh(primitives=list(primitives)))
        return len(self.gltf.meshes) - 1

    def save(self, path: Path, layout: str = "glb") -> Path:
        blob = bytes(self.blob) + b"\0" * (-len(self.blob) % 4)
        self.gltf.buffers = [pygltflib.Buffer(byteLength=len(blob))]
        if layout == "glb":
            self.gltf.set_binary_blob(blob)
            self.gltf.save_binary(str(path))
        elif layout == "embedded":
            self.gltf.buffers[0].uri = (
                pygltflib.DATA_URI_HEADER + __import__("base64").b64encode(blob).decode()
            )
            self.gltf.save_json(str(path))
        else:  # external, with a name that must be URL-decoded
            (path.parent / "the buffer.bin").write_bytes(blob)
            self.gltf.buffers[0].uri = "the%20buffer.bin"
            self.gltf.save_json(str(path))
        return path


def quaternion(axis, degrees):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    half = np.deg2rad(degrees) / 2
    return [*(axis * np.sin(half)).tolist(), float(np.cos(half))]


def rotation(axis, degrees):
    x, y, z, w = quaternion(axis, degrees)
    return trimesh.transformations.quaternion_matrix([w, x, y, z])


def creature(path: Path, layout: str = "glb"):
    """A file with the troubles of real assets, and what the reader must make of it.

    - an armature node with a rotation and centimetre scale, a rest pose that is not the bind pose
      (spine bent 40 degrees), and a non-joint node between hips and spine;
    - skin joints in the order [ctrl, hips, spine, head, tail, ik_foot]: `ctrl` a separate unweighted
      root and `ik_foot` an unweighted leaf, both to be pruned;
    - body: indexed, JOINTS_0 unsigned bytes, WEIGHTS_0 normalized unsigned shorts;
    - head: unindexed, sparse positions, JOINTS_0/WEIGHTS_0 + JOINTS_1/WEIGHTS_1 normalized bytes;
    - a line primitive (ignored), a rigid hat under the head node (no skin), a static ground prop.
    """
    bind = {
        "hips": [0, 0, 0],
        "spine": [0, 0, 0.5],
        "head": [0, 0, 0.9],
        "tail": [0, 0, -0.5],
        "ik_foot": [0.3, 0, -0.6],
        "ctrl": [2, 0, 0],
    }
    bind_matrix = {name: trimesh.transformations.translation_matrix(p) for name, p in bind.items()}
    bind_matrix["head"] = bind_matrix["head"] @ rotation([0, 0, 1], 90)  # a bind rotation: must be used
    builder = SceneBuilder()
    armature = builder.node(name="Armature", rotation=quaternion([1, 0, 0], 90), scale=[0.01] * 3)
    nodes = {"hips": builder.node(armature, name="hips", translation=[0, 0, 0])}
    offset = builder.node(nodes["hips"], name="offset_group", translation=[0, 0, 0.1])
    nodes["spine"] = builder.node(
        offset, name="spine", translation=[0, 0, 0.4], rotation=quaternion([0, 1, 0], 40)
    )
    nodes["head"] = builder.node(nodes["spine"], name="head", translation=[0, 0, 0.4])
    nodes["tail"] = builder.node(nodes["hips"], name="tail", translation=[0, 0, -0.5])
    nodes["ik_foot"] = builder.node(nodes["hips"], name="ik_foot", translation=[0.3, 0, -0.6])
    nodes["ctrl"] = builder.node(None, name="ctrl", translation=[2, 0, 0])
    order = ["ctrl", "hips", "spine", "head", "tail", "ik_foot"]
    ibm = np.stack([np.linalg.inv(bind_matrix[name]).T.reshape(16) for name in order])  # column-major
    builder.gltf.skins.append(
        pygltflib.Skin(
            joints=[nodes[n] for n in order], inverseBindMatrices=builder.accessor(ibm, FLOAT, "MAT4")
        )
    )

    body = trimesh.creation.capsule(height=1.2, radius=0.25, count=[10, 10])
    body_v = np.asarray(body.vertices, np.float32) + np.float32([0, 0, 0.05])
    weighted = ["hips", "spine", "head", "tail"]
    distance = np.linalg.norm(body_v[:, None] - np.asarray([bind[n] for n in weighted])[None], axis=2)
    soft = np.exp(-distance / 0.15)
    soft /= soft.sum(1, keepdims=True)
    quantized = np.round(soft * 65535).astype(np.int64)
    quantized[np.arange(len(body_v)), quantized.argmax(1)] += 65535 - quantized.sum(1)
    body_primitive = pygltflib.Primitive(
        attributes=pygltflib.Attributes(
            POSITION=builder.accessor(body_v, FLOAT, "VEC3"),
            JOINTS_0=builder.accessor(
                np.tile([order.index(n) for n in weighted], (len(body_v), 1)), UBYTE, "VEC4"
            ),
            WEIGHTS_0=builder.accessor(quantized, USHORT, "VEC4", normalized=True),
        ),
        indices=builder.accessor(body.faces.reshape(-1), USHORT, "SCALAR"),
    )

    sphere = trimesh.creation.icosphere(subdivisions=1, radius=0.2)
    head_v = np.asarray(sphere.vertices[sphere.faces.reshape(-1)], np.float32) + np.float32([0, 0, 1.0])
    stored = head_v.copy()
    stored[:3] = 0  # the true values come from the sparse accessor
    n = len(head_v)
    head_primitive = pygltflib.Primitive(
        attributes=pygltflib.Attributes(
            POSITION=builder.accessor(stored, FLOAT, "VEC3", sparse=([0, 1, 2], head_v[:3])),
            JOINTS_0=builder.accessor(np.tile([order.index("head"), 0, 0, 0], (n, 1)), USHORT, "VEC4"),
            WEIGHTS_0=builder.accessor(np.tile([200, 0, 0, 0], (n, 1)), UBYTE, "VEC4", normalized=True),
            JOINTS_1=builder.accessor(np.tile([order.index("spine"), 0, 0, 0], (n, 1)), USHORT, "VEC4"),
            WEIGHTS_1=builder.accessor(np.tile([55, 0, 0, 0], (n, 1)), UBYTE, "VEC4", normalized=True),
        )
    )
    lines = pygltflib.Primitive(
        mode=1, attributes=pygltflib.Attributes(POSITION=builder.accessor(np.zeros((2, 3)), FLOAT, "VEC3"))
    )
    builder.node(
        None,
        name="body",
        mesh=builder.mesh(body_primitive, head_primitive, lines),
        skin=0,
        translation=[5, 5, 5],
    )  # ignored for skinned meshes (spec)

    hat = trimesh.creation.box(extents=[0.1, 0.1, 0.1])
    hat_local = trimesh.transformations.translation_matrix([0, 0, 0.25])
    hat_mesh = builder.mesh(
        pygltflib.Primitive(
            attributes=pygltflib.Attributes(POSITION=builder.accessor(hat.vertices, FLOAT, "VEC3")),
            indices=builder.accessor(hat.faces.reshape(-1), UINT, "SCALAR"),
        )
    )
    builder.node(nodes["head"], name="hat", mesh=hat_mesh, translation=[0, 0, 0.25])
    builder.node(None, name="ground", mesh=hat_mesh, scale=[10, 10, 0.1])
    builder.save(path, layout)

    hat_v = trimesh.transform_points(hat.vertices, bind_matrix["head"] @ hat_local)
    weights = np.zeros((len(body_v) + n + len(hat_v), 4))
    weights[: len(body_v)] = quantized / 65535
    weights[len(body_v) : len(body_v) + n, [2, 1]] = [200 / 255, 55 / 255]
    weights[len(body_v) + n :, 2] = 1
    expected = {
        "names": weighted,
        "joints": np.asarray([bind[name] for name in weighted]),
        "parents": [-1, 0, 1, 0],
        "vertices": np.concatenate([body_v, head_v, hat_v]),
        "faces": np.concatenate(
            [body.faces, np.arange(n).reshape(-1, 3) + len(body_v), hat.faces + len(body_v) + n]
        ),
        "weights": weights,
    }
    return path, expected


@pytest.mark.parametrize("layout, suffix", [("glb", "glb"), ("embedded", "gltf"), ("external", "gltf")])
def test_realistic_file(tmp_path, layout, suffix):
    path, expected = creature(tmp_path / f"creature.{suffix}", layout)
    mesh = read_gltf(path)
    assert mesh.rig.names == expected["names"]
    np.testing.assert_allclose(mesh.rig.joints, expected["joints"], atol=1e-6)  # from the IBMs
    np.testing.assert_array_equal(mesh.rig.parents, expected["parents"])
    np.testing.assert_allclose(mesh.vertices, expected["vertices"], atol=1e-5)
    np.testing.assert_array_equal(mesh.faces, expected["faces"])
    np.testing.assert_allclose(mesh.rig.weights, expected["weights"], atol=1e-6)
    notes = "\n".join(mesh.notes)
    assert "pruned 2 helper bones without skin weight: ctrl, ik_foot" in notes
    assert "left out mesh" in notes and "no skin and is not under a joint" in notes
    assert "left out a point/line primitive" in notes
    assert "the node rest pose differs from the bind pose" in notes


def random_rig(rng, num_vertices, parents):
    weights = rng.random((num_vertices, len(parents))) ** 4
    weights[np.arange(num_vertices), rng.integers(0, len(parents), num_vertices)] += 1
    return Rig(
        rng.normal(size=(len(parents), 3)),
        parents,
        [f"j{k}" for k in range(len(parents))],
        weights / weights.sum(1, keepdims=True),
    )


@pytest.mark.parametrize("suffix", ["glb", "gltf"])
def test_round_trip(tmp_path, suffix):
    rng = np.random.default_rng(1)
    sphere = trimesh.creation.icosphere(subdivisions=2)
    parents = np.array([-1, 0, 1, 1, 0, 4, 5])
    rig = random_rig(rng, len(sphere.vertices), parents)
    rig.weights[:7] = np.eye(7)  # every joint keeps some weight after the top-4 cut
    path = tmp_path / f"out.{suffix}"
    write_gltf(path, sphere.vertices, sphere.faces, rig, normals=sphere.vertex_normals)
    back = read_gltf(path)
    ids, values = top_influences(rig.weights)
    truncated = np.zeros_like(rig.weights)
    for slot in range(4):  # padding slots repeat joint 0 with weight 0: add, do not overwrite
        truncated[np.arange(len(ids)), ids[:, slot]] += values[:, slot]
    assert back.rig.names == rig.names and back.notes == []
    np.testing.assert_array_equal(back.rig.parents, parents)
    np.testing.assert_allclose(back.rig.joints, rig.joints, atol=1e-6)
    np.testing.assert_allclose(back.rig.weights, truncated, atol=1e-6)
    np.testing.assert_allclose(back.vertices, sphere.vertices, atol=1e-6)
    np.testing.assert_array_equal(back.faces, sphere.faces)
    # the node rest pose is the bind pose: translations relative to the parent, no rotation
    document = pygltflib.GLTF2.load(str(path))
    assert all(node.rotation is None for node in document.nodes)
    np.testing.assert_allclose(document.nodes[2].translation, rig.joints[2] - rig.joints[1], atol=1e-6)


def test_top_influences():
    ids, values = top_influences(np.array([[0.1, 0.2, 0.3, 0.15, 0.25], [1, 0, 0, 0, 0]]))
    np.testing.assert_array_equal(ids, [[2, 4, 1, 3], [0, 0, 0, 0]])
    np.testing.assert_allclose(values[0], np.array([0.3, 0.25, 0.2, 0.15]) / 0.9, rtol=1e-6)
    np.testing.assert_allclose(values[1], [1, 0, 0, 0])


def test_khronos_samples():
    """Two Khronos sample models (licenses in tests/fixtures/khronos/README.md)."""
    simple = read_gltf(FIXTURES / "RiggedSimple.gltf")
    # the IBMs put the joints on the cylinder's axis at its bottom and middle; the nodes' rest
    # transforms, through the root's -90 degree matrix, would put them elsewhere
    np.testing.assert_allclose(simple.rig.joints, [[0, 0, -4.18033], [0, 0.027977, 0.006747]], atol=1e-5)
    np.testing.assert_array_equal(simple.rig.parents, [-1, 0])
    assert simple.vertices.shape == (96, 3) and simple.faces.shape == (188, 3)
    skin = read_gltf(FIXTURES / "SimpleSkin.gltf")  # four data-URI buffers
    np.testing.assert_allclose(skin.rig.joints, [[0, 1, 0], [0, 1, 0]])
    np.testing.assert_allclose(skin.rig.weights[:, 1], [0, 0, 0.25, 0.25, 0.5, 0.5, 0.75, 0.75, 1, 1])


# ---------------------------------------------------------------------------------------------
# Bad files


def triangle_file(
    path, positions=None, joints=None, weights=None, parents=(None, 0), layout="glb", edit=None
):
    """A skinned triangle pair over joints `a` (root) and `b` (child of `parents[1]`'s joint)."""
    builder = SceneBuilder()
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]) if positions is None else positions
    count = len(positions)
    joints = np.tile([0, 1, 0, 0], (count, 1)) if joints is None else joints
    weights = np.tile([0.5, 0.5, 0, 0], (count, 1)) if weights is None else weights
    a = builder.node(None, name="a")
    b = builder.node(None if parents[1] is None else a, name="b", translation=[0, 1, 0])
    ibm = np.stack(
        [
            np.eye(4).reshape(16),
            np.linalg.inv(trimesh.transformations.translation_matrix([0, 1, 0])).T.reshape(16),
        ]
    )
    builder.gltf.skins.append(
        pygltflib.Skin(joints=[a, b], inverseBindMatrices=builder.accessor(ibm, FLOAT, "MAT4"))
    )
    primitive = pygltflib.Primitive(
        attributes=pygltflib.Attributes(
            POSITION=builder.accessor(positions, FLOAT, "VEC3"),
            JOINTS_0=builder.accessor(joints, USHORT, "VEC4"),
            WEIGHTS_0=builder.accessor(weights, FLOAT, "VEC4"),
        ),
        indices=builder.accessor(np.array([0, 1, 2, 1, 3, 2])[: 6 if count else 0], USHORT, "SCALAR"),
    )
    builder.node(None, mesh=builder.mesh(primitive), skin=0)
    if edit:
        edit(builder.gltf)
    return builder.save(path, layout)


def test_triangle_file_is_good(tmp_path):
    mesh = read_gltf(triangle_file(tmp_path / "good.glb"))
    np.testing.assert_allclose(mesh.rig.joints, [[0, 0, 0], [0, 1, 0]])


@pytest.mark.parametrize(
    "mode, triangles",
    [(5, [[0, 1, 2], [2, 1, 1], [2, 1, 3], [3, 1, 2]]), (6, [[0, 1, 2], [0, 2, 1], [0, 1, 3], [0, 3, 2]])],
)
def test_strips_and_fans(tmp_path, mode, triangles):
    path = triangle_file(
        tmp_path / "strip.glb", edit=lambda g: setattr(g.meshes[0].primitives[0], "mode", mode)
    )
    np.testing.assert_array_equal(read_gltf(path).faces, triangles)  # indices 0 1 2 1 3 2


def glb_bytes(tmp_path):
    return triangle_file(tmp_path / "source.glb").read_bytes()


BAD = {
    "random bytes": (lambda tmp: b"\x00garbage" * 20, "not a readable glTF/GLB file"),
    "truncated header": (lambda tmp: glb_bytes(tmp)[:20], "not a readable glTF/GLB file"),
    "truncated half": (
        lambda tmp: glb_bytes(tmp)[: len(glb_bytes(tmp)) // 2],
        "not a readable glTF/GLB file",
    ),
    "truncated binary": (lambda tmp: glb_bytes(tmp)[:-40], "(truncated?)"),
    "empty file": (lambda tmp: b"", "not a readable glTF/GLB file"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_corrupt_files(tmp_path, case):
    make, message = BAD[case]
    path = tmp_path / "broken.glb"
    path.write_bytes(make(tmp_path))
    with pytest.raises(RigFileError) as caught:
        read_gltf(path)
    assert str(caught.value).startswith(f"{path}: ") and message in str(caught.value)


def edit_ibm_count(gltf):
    gltf.accessors[0].count = 1


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"parents": (None, None)}, "several roots: 'a', 'b' each carry skin weight, and no node holds them"),
        ({"weights": np.tile([0.5, 0.3, 0, 0], (4, 1))}, "skin weights of vertex 0 sum to 0.8000, not 1"),
        (
            {"positions": np.array([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0], [1, 1, 0]])},
            "vertex 2 has a non-finite coordinate",
        ),
        ({"joints": np.tile([0, 7, 0, 0], (4, 1))}, "JOINTS_0 names a joint outside the skin's 2"),
        (
            {"positions": np.zeros((0, 3)), "joints": np.zeros((0, 4)), "weights": np.zeros((0, 4))},
            "the mesh has no vertices",
        ),
        (
            {"edit": lambda g: setattr(g, "extensionsRequired", ["KHR_draco_mesh_compression"])},
            "uses KHR_draco_mesh_compression",
        ),
        (
            {"edit": lambda g: setattr(g.meshes[0].primitives[0].attributes, "POSITION", 99)},
            "refers to accessors[99]",
        ),
        ({"edit": edit_ibm_count}, "1 inverse bind matrices for 2 joints"),
        (
            {"edit": lambda g: setattr(g.accessors[1], "count", 3)},
            "a triangle index points past the primitive's 3",
        ),
        (
            {"edit": lambda g: setattr(g.accessors[2], "count", 3)},
            "JOINTS_0/WEIGHTS_0 do not hold 4 values for each",
        ),
        (
            {"edit": lambda g: setattr(g.skins[0], "inverseBindMatrices", None)},
            "has no inverse bind matrices",
        ),
        ({"edit": lambda g: setattr(g, "skins", []) or setattr(g.nodes[2], "skin", None)}, "no skinned mesh"),
    ],
)
def test_bad_skins(tmp_path, kwargs, message):
    path = triangle_file(tmp_path / "bad.glb", **kwargs)
    with pytest.raises(RigFileError) as caught:
        read_gltf(path)
    assert str(caught.value).startswith(f"{path}: ") and message in str(caught.value), str(caught.value)


def test_several_roots_are_joined_under_their_common_ancestor(tmp_path):
    """Weighted joints `a` and `b` under a node `group` that is not a joint of the skin; the
    bind pose is the rest pose moved by +5 in x (an armature offset): `group` becomes the root,
    placed as its rest transform seen from `a`'s bind, (5, 0, 2)."""
    builder = SceneBuilder()
    group = builder.node(None, name="group", translation=[0, 0, 2])
    a = builder.node(group, name="a", translation=[0, 0.5, 0])
    b = builder.node(group, name="b", translation=[0, 1, 0])
    binds = [[5, 0.5, 2], [5, 1, 2]]
    ibm = np.stack([trimesh.transformations.translation_matrix(-np.array(t)).T.reshape(16) for t in binds])
    builder.gltf.skins.append(
        pygltflib.Skin(joints=[a, b], inverseBindMatrices=builder.accessor(ibm, FLOAT, "MAT4"))
    )
    primitive = pygltflib.Primitive(
        attributes=pygltflib.Attributes(
            POSITION=builder.accessor(np.array([[5, 0, 2], [6, 0, 2], [5, 1, 2], [6, 1, 2]]), FLOAT, "VEC3"),
            JOINTS_0=builder.accessor(np.tile([0, 1, 0, 0], (4, 1)), USHORT, "VEC4"),
            WEIGHTS_0=builder.accessor(np.eye(4)[[0, 0, 1, 1]], FLOAT, "VEC4"),
        ),
        indices=builder.accessor(np.array([0, 1, 2, 1, 3, 2]), USHORT, "SCALAR"),
    )
    builder.node(None, mesh=builder.mesh(primitive), skin=0)
    mesh = read_gltf(builder.save(tmp_path / "two_roots.glb"))
    assert mesh.rig.names == ["a", "b", "group"]
    np.testing.assert_array_equal(mesh.rig.parents, [2, 2, -1])
    np.testing.assert_allclose(mesh.rig.joints, [[5, 0.5, 2], [5, 1, 2], [5, 0, 2]], atol=1e-6)
    np.testing.assert_allclose(mesh.rig.weights[:, 2], 0)
    assert mesh.notes == [
        "joined the roots 'a', 'b' under their common ancestor node 'group', "
        "added as a joint at its rest position"
    ]


def test_weights_within_tolerance_are_renormalised(tmp_path):
    path = triangle_file(tmp_path / "close.glb", weights=np.tile([0.5, 0.496, 0, 0], (4, 1)))
    with pytest.raises(RigFileError, match="sum to 0.9960"):
        read_gltf(path)
    mesh = read_gltf(path, renormalize_tolerance=0.01)
    np.testing.assert_allclose(mesh.rig.weights.sum(1), 1, atol=1e-6)
    assert "renormalised the skin weights of 4 of 4 vertices" in mesh.notes[0]


def test_missing_external_buffer(tmp_path):
    path = triangle_file(tmp_path / "external.gltf", layout="external")
    (tmp_path / "the buffer.bin").unlink()
    with pytest.raises(RigFileError, match="buffer 0: cannot read"):
        read_gltf(path)


def test_writer_rejects_bad_input(tmp_path):
    rig = Rig(np.zeros((1, 3)), [-1], ["a"], np.ones((3, 1)))
    with pytest.raises(ValueError, match="must end in .glb or .gltf"):
        write_gltf(tmp_path / "x.fbx", np.eye(3), [[0, 1, 2]], rig)
    with pytest.raises(ValueError, match="skin weights cover 3 vertices, the mesh has 4"):
        write_gltf(tmp_path / "x.glb", np.eye(4, 3), [[0, 1, 2]], rig)
