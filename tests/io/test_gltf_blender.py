"""Blender reads what `write_gltf` writes, and `read_gltf` reads what Blender writes.

Optional: runs where `bpy` is installed (`pip install -e ".[blender]"`), skipped elsewhere.
"""

import numpy as np
import pytest
import trimesh

from rig_lightning.io.gltf import read_gltf
from rig_lightning.io.gltf_writer import top_influences, write_gltf
from rig_lightning.rig import Rig

bpy = pytest.importorskip("bpy")
pytestmark = pytest.mark.blender

NAMES = ["hips", "spine", "head", "arm.L"]


def capsule_rig():
    mesh = trimesh.creation.capsule(height=1.0, radius=0.2, count=[10, 10])
    vertices = np.asarray(mesh.vertices, np.float32)
    joints = np.array([[0, 0, -0.45], [0, 0, 0], [0, 0, 0.45], [0.1, 0, 0.2]], np.float32)
    distance = np.linalg.norm(vertices[:, None] - joints[None], axis=2)
    weights = np.exp(-distance / 0.1)
    return vertices, mesh.faces, Rig(joints, [-1, 0, 1, 1], NAMES, weights / weights.sum(1, keepdims=True))


def y_up_to_z_up(points):
    points = np.asarray(points)
    return np.stack([points[..., 0], -points[..., 2], points[..., 1]], -1)


def test_blender_imports_an_armature_with_vertex_groups(tmp_path):
    vertices, faces, rig = capsule_rig()
    path = tmp_path / "capsule.glb"
    write_gltf(path, vertices, faces, rig)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=str(path))
    (armature,) = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    (mesh,) = [o for o in bpy.data.objects if o.type == "MESH" and len(o.vertex_groups)]
    bones = {bone.name: bone for bone in armature.data.bones}
    assert [(n, bones[n].parent.name if bones[n].parent else None) for n in NAMES] == [
        ("hips", None),
        ("spine", "hips"),
        ("head", "spine"),
        ("arm.L", "spine"),
    ]
    heads = np.array([list(armature.matrix_world @ bones[n].head_local) for n in NAMES])
    np.testing.assert_allclose(heads, y_up_to_z_up(rig.joints), atol=1e-5)
    assert [g.name for g in mesh.vertex_groups] == NAMES
    ids, values = top_influences(rig.weights)
    expected = np.zeros_like(rig.weights)
    for slot in range(4):
        expected[np.arange(len(ids)), ids[:, slot]] += values[:, slot]
    got = np.zeros((len(mesh.data.vertices), len(NAMES)))
    for i, vertex in enumerate(mesh.data.vertices):
        for group in vertex.groups:
            got[i, group.group] = group.weight
    positions = np.array([list(mesh.matrix_world @ v.co) for v in mesh.data.vertices])
    nearest = np.linalg.norm(positions[:, None] - y_up_to_z_up(vertices)[None], axis=2).argmin(1)
    np.testing.assert_allclose(got, expected[nearest], atol=1e-5)


def test_reading_a_blender_export(tmp_path):
    vertices, faces, rig = capsule_rig()
    path = tmp_path / "capsule.glb"
    write_gltf(path, vertices, faces, rig)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=str(path))
    (armature,) = [o for o in bpy.data.objects if o.type == "ARMATURE"]
    bpy.context.view_layer.objects.active = armature
    bpy.ops.object.mode_set(mode="EDIT")
    helper = armature.data.edit_bones.new("ik_target")  # unweighted: must be pruned
    helper.head, helper.tail, helper.parent = (0.5, 0, 0), (0.5, 0, 0.1), armature.data.edit_bones["hips"]
    bpy.ops.object.mode_set(mode="OBJECT")
    armature.scale = (0.01, 0.01, 0.01)  # centimetres, as many real files
    exported = tmp_path / "blender.glb"
    bpy.ops.export_scene.gltf(filepath=str(exported), export_format="GLB", export_animations=False)
    mesh = read_gltf(exported)
    assert mesh.rig.names == NAMES
    np.testing.assert_array_equal(mesh.rig.parents, [-1, 0, 1, 1])
    assert mesh.notes == ["pruned 1 helper bones without skin weight: ik_target"]
    # joints and vertices share one frame (here scaled by the armature's 0.01)
    np.testing.assert_allclose(mesh.rig.joints, rig.joints * 0.01, atol=1e-6)
    np.testing.assert_allclose(np.abs(mesh.vertices).max(0), np.abs(vertices).max(0) * 0.01, rtol=1e-4)
