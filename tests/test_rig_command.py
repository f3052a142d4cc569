"""`rig-lightning rig`: what the written files hold, the steps on their own, and bad inputs."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
import trimesh

from rig_lightning.__main__ import main
from rig_lightning.data import sample_surface
from rig_lightning.inference import (
    SKIN_CHUNK,
    RigOptions,
    blend_nearest,
    generate_skeleton,
    skin_mesh,
    skin_vertices,
    vertex_normals,
)
from rig_lightning.io.gltf import read_gltf
from rig_lightning.io.gltf_writer import write_gltf
from rig_lightning.io.mesh import load_mesh
from rig_lightning.io.rignet import read_rignet
from rig_lightning.model import Skeleton
from rig_lightning.model_files import load_model
from rig_lightning.rig import Frame, Rig
from rig_lightning.rig_command import find_inputs, output_names

pytestmark = pytest.mark.usefixtures("single_thread")


def capsule(path, scale=30.0, offset=(5.0, 100.0, -3.0)):
    """A capsule mesh in its own units and placement (not the model frame), written to `path`."""
    mesh = trimesh.creation.capsule(height=1.0, radius=0.2, count=[8, 8])
    mesh.apply_scale(scale)
    mesh.apply_translation(offset)
    mesh.export(path)
    return path


def rig_args(tiny_model_dir, out, *inputs, joints=4):
    return [
        "rig",
        *map(str, inputs),
        "--out",
        str(out),
        "--model",
        str(tiny_model_dir),
        "--max_joints",
        str(joints),
        "--min_joints",
        str(joints),
        "--samples",
        "2",
        "--seed",
        "7",
    ]


def test_the_glb_holds_the_predicted_rig_and_the_input_mesh(tiny_model_dir, tmp_path):
    path = capsule(tmp_path / "capsule.obj")
    assert main(rig_args(tiny_model_dir, tmp_path / "out", path)) == 0

    # the prediction, made here step by step
    model = load_model(tiny_model_dir)
    vertices, faces = load_mesh(path)
    frame = Frame.of(vertices)
    unit = frame.to_unit(vertices)
    with torch.inference_mode():
        skeleton, points, normals = generate_skeleton(
            model, unit, faces, RigOptions(samples=2, seed=7, max_joints=4, min_joints=4)
        )
        (dense,) = model.skin_weights(
            torch.from_numpy(points)[None],
            torch.from_numpy(normals)[None],
            [skeleton],
            query=[torch.from_numpy(unit)],
            query_normals=[torch.from_numpy(vertex_normals(unit, faces))],
        )
    joints = frame.from_unit(skeleton.joints.numpy())

    written = read_gltf(tmp_path / "out" / "capsule.glb")
    np.testing.assert_array_equal(written.vertices, vertices)  # original units and placement
    np.testing.assert_array_equal(written.faces, faces)
    assert written.rig.num_joints == 4  # with 4 joints every joint is a top-4 influence: none pruned
    np.testing.assert_allclose(written.rig.joints, joints, atol=1e-3 * 30)  # float32 rounding at scale 30
    np.testing.assert_array_equal(written.rig.parents, skeleton.parents.numpy())
    np.testing.assert_allclose(written.rig.weights, dense.numpy(), atol=1e-3)
    assert np.abs(joints - frame.from_unit(np.zeros((1, 3)))).max() > 1  # joints really were moved back

    rignet = read_rignet(path, tmp_path / "out" / "capsule_rig.txt")  # vertex ids in the OBJ's order
    np.testing.assert_allclose(rignet.rig.joints, joints, atol=1e-3 * 30)
    np.testing.assert_array_equal(rignet.rig.parents, skeleton.parents.numpy())
    np.testing.assert_allclose(rignet.rig.weights, dense.numpy(), atol=1e-3)

    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    (entry,) = summary["inputs"]
    assert (entry["joints"], entry["vertices"], entry["faces"]) == (4, len(vertices), len(faces))
    assert entry["score"] == pytest.approx(skeleton.score)
    assert (summary["rigged"], summary["failed"]) == (1, 0)
    assert open(entry["outputs"]["png"], "rb").read(8) == b"\x89PNG\r\n\x1a\n"


def test_a_rigged_glb_is_rigged_afresh_in_its_own_placement(tiny_model_dir, tmp_path):
    path = capsule(tmp_path / "capsule.obj", scale=0.02, offset=(0.0, 0.5, 0.0))
    vertices, faces = load_mesh(path)
    weights = np.full((len(vertices), 2), 0.5, np.float32)
    write_gltf(
        tmp_path / "rigged.glb", vertices, faces, Rig([[0, 0.5, 0], [0, 0.51, 0]], [-1, 0], weights=weights)
    )
    assert main(rig_args(tiny_model_dir, tmp_path / "out", tmp_path / "rigged.glb", joints=3)) == 0
    written = read_gltf(tmp_path / "out" / "rigged.glb")
    np.testing.assert_array_equal(written.vertices, vertices)
    assert written.rig.num_joints == 3  # the model's skeleton, not the file's old one


def test_skin_vertices_keeps_the_four_largest_weights_in_chunks(tiny_model_dir):
    model = load_model(tiny_model_dir)
    g = torch.Generator().manual_seed(0)
    points = torch.rand(64, 3, generator=g) - 0.5
    normals = torch.nn.functional.normalize(torch.randn(64, 3, generator=g), dim=-1)
    vertices = torch.rand(50, 3, generator=g) - 0.5
    vertex_normal = torch.nn.functional.normalize(torch.randn(50, 3, generator=g), dim=-1)
    skeleton = Skeleton(torch.rand(7, 3, generator=g) - 0.5, torch.tensor([-1, 0, 0, 1, 1, 2, 5]))
    with torch.inference_mode():
        (dense,) = model.skin_weights(
            points[None], normals[None], [skeleton], query=[vertices], query_normals=[vertex_normal]
        )
        kept = skin_vertices(model, points, normals, skeleton, vertices, vertex_normal, chunk=7)
        full = skin_vertices(
            model, points, normals, skeleton, vertices, vertex_normal, influences=None, chunk=16
        )
    np.testing.assert_allclose(full, dense.numpy(), rtol=1e-5, atol=1e-6)  # chunks change nothing
    top = np.argsort(-dense.numpy(), axis=1)[:, :4]
    expected = np.zeros_like(full)
    np.put_along_axis(expected, top, np.take_along_axis(full, top, 1), 1)
    expected /= expected.sum(1, keepdims=True)
    np.testing.assert_allclose(kept, expected, rtol=1e-5, atol=1e-6)
    assert ((kept > 0).sum(1) == 4).all()


def test_blend_nearest_is_the_inverse_distance_blend_of_four_anchors():
    anchors = np.array([[0, 0, 0], [1, 0, 0], [0, 3, 0], [0, 0, 4], [50, 50, 50]], np.float32)
    weights = np.eye(5, dtype=np.float32)  # anchor i: all weight on joint i
    vertices = np.array([[0.25, 0, 0], [1, 0, 0]], np.float32)
    got = blend_nearest(anchors, weights, vertices)
    # vertex 0: distances 0.25, 0.75, ~3.01, ~4.01 -> inverse distances, normalised
    inverse = 1 / np.linalg.norm(anchors[:4] - vertices[0], axis=1)
    np.testing.assert_allclose(got[0], np.append(inverse / inverse.sum(), 0), rtol=1e-5)
    np.testing.assert_allclose(got[1], [0, 1, 0, 0, 0], atol=1e-6)  # on an anchor: its weights


def test_skin_points_bounds_the_queries_of_a_large_mesh(tiny_model_dir):
    model = load_model(tiny_model_dir)
    mesh = trimesh.creation.icosphere(subdivisions=3)  # 642 vertices
    vertices, faces = np.asarray(mesh.vertices, np.float32) * 0.5, mesh.faces
    skeleton = Skeleton(
        torch.tensor([[0, 0, 0], [0, 0.3, 0], [0.2, 0, 0], [0, -0.3, 0], [0, 0, 0.3]]),
        torch.tensor([-1, 0, 0, 0, 0]),
    )
    points, normals, _ = sample_surface(vertices, faces, None, 64, np.random.default_rng(0))
    queries = []
    original = model.skin_weights
    model.skin_weights = lambda *a, query, **k: (
        queries.append(len(query[0])) or original(*a, query=query, **k)
    )
    with torch.inference_mode():
        exact, _ = skin_mesh(model, points, normals, skeleton, vertices, faces, RigOptions(skin_points=1000))
        assert queries == [642]  # no more vertices than skin_points: every vertex is a query
        blended, _ = skin_mesh(model, points, normals, skeleton, vertices, faces, RigOptions(skin_points=200))
    assert queries == [642, 200]
    assert ((blended > 0).sum(1) <= 4).all()
    np.testing.assert_allclose(blended.sum(1), 1, atol=1e-5)
    # the blend follows the network: each vertex's strongest joint mostly agrees
    assert (blended.argmax(1) == exact.argmax(1)).mean() > 0.8


def test_vertex_normals_are_area_weighted_face_normals():
    # a unit square in z = 0 (two triangles facing +z) and a small triangle facing +x at vertex 0
    vertices = np.array(
        [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 0.1], [0, 0.1, 0], [5, 5, 5]], np.float32
    )
    faces = np.array([[0, 1, 2], [0, 2, 3], [0, 5, 4]])
    normals = vertex_normals(vertices, faces)
    np.testing.assert_allclose(normals[[1, 2, 3]], [[0, 0, 1]] * 3, atol=1e-6)
    # vertex 0: area 1 (two halves) along +z, area 0.005 along +x
    np.testing.assert_allclose(normals[0], np.array([0.005, 0, 1]) / np.hypot(0.005, 1), atol=1e-6)
    np.testing.assert_array_equal(normals[6], [0, 0, 0])  # used by no face


def test_folders_are_searched_and_names_stay_unique(tmp_path):
    for name in ("a/x.obj", "b/x.ply", "b/notes.txt", "out/old.glb"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text("")
    found = find_inputs([tmp_path / "missing.stl", tmp_path], tmp_path / "out")
    assert found == [tmp_path / "missing.stl", tmp_path / "a/x.obj", tmp_path / "b/x.ply"]
    assert output_names(found) == ["missing", "x", "x-2"]


def bad_inputs(folder):
    """Broken inputs -> the reason each must be reported with."""
    (folder / "empty.obj").write_text("")
    (folder / "text.glb").write_text("not a mesh")
    trimesh.PointCloud(np.random.default_rng(0).random((50, 3))).export(folder / "cloud.ply")
    (folder / "nan.obj").write_text("v 0 0 0\nv 1 0 nan\nv 0 1 0\nf 1 2 3\n")
    (folder / "flat.obj").write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")  # a line: no area
    return {
        "empty.obj": "the mesh has no vertices",
        "text.glb": "not a readable mesh",
        "cloud.ply": "a point cloud without faces; a surface mesh is needed",
        "nan.obj": "vertex 1 has a non-finite coordinate (NaN or infinity)",
        "flat.obj": "the mesh has no face with a positive area to sample from",
        "missing.stl": "no such file",
    }


def test_bad_inputs_are_reported_and_the_others_rigged(tiny_model_dir, tmp_path, capsys):
    folder = tmp_path / "inputs"
    folder.mkdir()
    reasons = bad_inputs(folder)
    capsule(folder / "good.obj")
    code = main(rig_args(tiny_model_dir, tmp_path / "out", folder, folder / "missing.stl"))
    assert code == 0
    entries = {e["name"]: e for e in json.loads((tmp_path / "out" / "summary.json").read_text())["inputs"]}
    assert "error" not in entries["good"] and (tmp_path / "out" / "good.glb").is_file()
    err = capsys.readouterr().err
    for file, reason in reasons.items():
        message = entries[file.split(".")[0]]["error"]
        assert message.startswith(str(folder / file) + ": ") and reason in message, message
        assert f"rig-lightning rig: {message}" in err
    assert "Traceback" not in err


def test_exit_code_is_1_when_nothing_could_be_rigged(tiny_model_dir, tmp_path, capsys):
    bad_inputs(tmp_path)
    assert main(rig_args(tiny_model_dir, tmp_path / "out", *sorted(tmp_path.glob("*.*")))) == 1
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["rigged"] == 0 and summary["failed"] == 5
    assert main(rig_args(tiny_model_dir, tmp_path / "out2", tmp_path / "out2")) == 1  # an empty folder
    assert "no mesh file found" in capsys.readouterr().err


def test_a_mesh_of_many_vertices_is_skinned_in_chunks(tiny_model_dir, tmp_path):
    n = 201  # 2 x 200 x 200 faces, 40,401 vertices: more than one skinning chunk
    assert SKIN_CHUNK < n * n
    x, y = np.meshgrid(np.linspace(0, 2, n), np.linspace(0, 1, n))
    vertices = np.stack([x, y, 0.1 * np.sin(5 * x)], -1).reshape(-1, 3)
    index = np.arange(n * n).reshape(n, n)
    a, b, c, d = (
        index[:-1, :-1].ravel(),
        index[:-1, 1:].ravel(),
        index[1:, :-1].ravel(),
        index[1:, 1:].ravel(),
    )
    faces = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    trimesh.Trimesh(vertices, faces, process=False).export(tmp_path / "sheet.ply")
    assert main(rig_args(tiny_model_dir, tmp_path / "out", tmp_path / "sheet.ply", joints=6)) == 0
    written = read_gltf(tmp_path / "out" / "sheet.glb")
    assert len(written.vertices) == n * n and len(written.faces) == len(faces)
    assert written.rig.weights.shape[0] == n * n


def y_up_to_z_up(points):
    """glTF's and the FBX file's Y-up axes in Blender's Z-up scene."""
    points = np.asarray(points)
    return np.stack([points[..., 0], -points[..., 2], points[..., 1]], -1)


def blender_rig(bpy):
    """The one armature and the one mesh of Blender's scene, and the mesh's weights (V, groups)."""
    (armature,) = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    (mesh,) = [o for o in bpy.data.objects if o.type == "MESH" and o.vertex_groups]  # not the bone shapes
    weight = np.zeros((len(mesh.data.vertices), len(mesh.vertex_groups)))
    for i, vertex in enumerate(mesh.data.vertices):
        for group in vertex.groups:
            weight[i, group.group] = group.weight
    return armature, mesh, weight


def assert_a_posed_leaf_moves_its_vertices(bpy, armature, mesh, weight):
    """Rotate the leaf bone with the most weight: the vertices it weighs move, no other does."""
    leaves = [g.index for g in mesh.vertex_groups if not armature.data.bones[g.name].children]
    leaf = max(leaves, key=lambda k: weight[:, k].sum())

    def world_positions():
        evaluated = mesh.evaluated_get(bpy.context.evaluated_depsgraph_get())
        return np.array([list(mesh.matrix_world @ v.co) for v in evaluated.data.vertices])

    rest = world_positions()
    pose_bone = armature.pose.bones[mesh.vertex_groups[leaf].name]
    pose_bone.rotation_mode = "XYZ"
    pose_bone.rotation_euler = (0.8, 0.0, 0.0)
    bpy.context.view_layer.update()
    moved = np.linalg.norm(world_positions() - rest, axis=1) > 1e-5
    assert moved.any() and not (moved & (weight[:, leaf] == 0)).any()
    assert moved[weight[:, leaf] > 0.05].mean() > 0.9


@pytest.mark.blender
def test_blender_imports_the_rigged_glb(tiny_model_dir, tmp_path):
    bpy = pytest.importorskip("bpy")
    path = capsule(tmp_path / "capsule.obj")
    assert main(rig_args(tiny_model_dir, tmp_path / "out", path, joints=4)) == 0
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=str(tmp_path / "out" / "capsule.glb"))
    armature, mesh, weight = blender_rig(bpy)
    assert len(armature.data.bones) == 4
    np.testing.assert_allclose(weight.sum(1), 1.0, atol=1e-4)
    assert_a_posed_leaf_moves_its_vertices(bpy, armature, mesh, weight)


@pytest.mark.blender
@pytest.mark.parametrize("preset", ["blender", "unity", "unreal"])
def test_rig_format_fbx_opens_in_blender(tiny_model_dir, tmp_path, preset):
    """`--format all`: the FBX holds the GLB's rig. Blender finds one armature whose bones are the
    joints (names, parents, heads where the joints are), one mesh with a vertex group per bone,
    weights summing to 1, and posing a bone moves part of the mesh."""
    bpy = pytest.importorskip("bpy")
    path = capsule(tmp_path / "capsule.obj")
    args = ["--format", "all", "--fbx_preset", preset]
    assert main(rig_args(tiny_model_dir, tmp_path / "out", path, joints=5) + args) == 0
    (entry,) = json.loads((tmp_path / "out" / "summary.json").read_text())["inputs"]
    assert set(entry["outputs"]) == {"glb", "fbx", "rig_txt", "png"}
    rig = read_gltf(tmp_path / "out" / "capsule.glb").rig
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.fbx(filepath=entry["outputs"]["fbx"])
    assert sorted(o.type for o in bpy.data.objects) == ["ARMATURE", "MESH"]  # no bone display shapes
    armature, mesh, weight = blender_rig(bpy)
    bones = armature.data.bones
    assert sorted(b.name for b in bones) == sorted(rig.names)
    assert {b.name: b.parent.name if b.parent else None for b in bones} == {
        name: rig.names[p] if p >= 0 else None for name, p in zip(rig.names, rig.parents)
    }
    heads = np.array([list(armature.matrix_world @ bones[name].head_local) for name in rig.names])
    np.testing.assert_allclose(heads, y_up_to_z_up(rig.joints), atol=1e-4 * 30)  # 1e-4 of the 30-unit capsule
    assert sorted(g.name for g in mesh.vertex_groups) == sorted(rig.names)
    np.testing.assert_allclose(weight.sum(1), 1.0, atol=1e-4)
    assert_a_posed_leaf_moves_its_vertices(bpy, armature, mesh, weight)


def test_format_fbx_without_blender_is_one_line(tiny_model_dir, tmp_path, monkeypatch, capsys):
    import importlib.util

    find_spec = importlib.util.find_spec
    monkeypatch.setattr(  # bpy not installed
        importlib.util, "find_spec", lambda name, *args: None if name == "bpy" else find_spec(name, *args)
    )
    path = capsule(tmp_path / "capsule.obj")
    assert main(rig_args(tiny_model_dir, tmp_path / "out", path) + ["--format", "fbx"]) == 2
    assert capsys.readouterr().err.strip().splitlines() == [
        "rig-lightning rig: --format fbx writes FBX through Blender, which needs bpy: "
        'pip install "rig-lightning[blender]" (bpy, Blender 4.5 as a Python module)'
    ]
