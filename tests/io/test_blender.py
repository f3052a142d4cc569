"""FBX and COLLADA through Blender (rig_lightning/io/blender.py): files Blender writes from a
synthetic rig read back to the same rig, and bad files become one line each in report.json.

Runs where `bpy` is installed (the [blender] extra; .ci/run has a virtual environment with it).
"""

import json

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from data_tools.__main__ import main as rig_data
from rig_lightning.io.gltf_writer import top_influences, write_gltf
from rig_lightning.io.readers import read_rigged
from rig_lightning.rig import Frame, Rig

bpy = pytest.importorskip("bpy")
pytestmark = pytest.mark.blender

NAMES = ["hips", "spine", "chest", "neck", "head", "arm.L"]
PARENTS = [-1, 0, 1, 2, 3, 2]


def synthetic_rig(num_joints: int = 6, scale: float = 100.0):
    """A capsule in centimetres, off the origin, with a spine and an arm; top-4 weights (what
    a GLB holds), so every step of the round trip can be exact."""
    mesh = trimesh.creation.capsule(height=1.0, radius=0.2, count=[12, 12])
    shift = np.array([0.3, -0.2, 0.5])
    vertices = ((np.asarray(mesh.vertices) + shift) * scale).astype(np.float32)
    if num_joints == len(NAMES):
        joints = [[0, 0, -0.4], [0, 0, -0.15], [0, 0, 0.1], [0, 0, 0.3], [0, 0, 0.45], [0.12, 0, 0.15]]
        parents, names = PARENTS, NAMES
    else:  # a chain
        joints = np.linspace([0, 0, -0.45], [0, 0, 0.45], num_joints)
        parents, names = np.arange(num_joints) - 1, [f"bone_{k}" for k in range(num_joints)]
    joints = (np.asarray(joints) + shift) * scale
    distance = np.linalg.norm(vertices[:, None] - joints[None], axis=2) / scale
    weights = np.exp(-distance / 0.08)
    ids, values = top_influences(weights / weights.sum(1, keepdims=True))
    top = np.zeros_like(weights)
    np.put_along_axis(top, ids, values, axis=1)
    return vertices, mesh.faces, Rig(joints.astype(np.float32), parents, names, top)


def blender_scene(glb, edit=None):
    """Blender's scene of one of our GLBs, without the importer's bone display shapes."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_scene.gltf(filepath=str(glb))
    for obj in [o for o in bpy.data.objects if o.type == "MESH" and not o.vertex_groups]:
        bpy.data.objects.remove(obj)
    if edit:
        edit()


def export(path):
    if path.suffix == ".fbx":
        bpy.ops.export_scene.fbx(filepath=str(path))  # Blender's defaults, "_end" leaf bones included
    else:
        bpy.ops.wm.collada_export(filepath=str(path))


def halve_the_first_weights():
    (mesh,) = [o for o in bpy.data.objects if o.type == "MESH"]
    for vertex in mesh.data.vertices[:10]:
        for group in vertex.groups:
            group.weight *= 0.5


def remove_the_armature():
    for obj in [o for o in bpy.data.objects if o.type == "ARMATURE"]:
        bpy.data.objects.remove(obj)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Good FBX and DAE files written by Blender from the synthetic rig, and bad ones."""
    folder = tmp_path_factory.mktemp("blender")
    vertices, faces, rig = synthetic_rig()
    write_gltf(folder / "source.glb", vertices, faces, rig)
    write_gltf(folder / "many.glb", *synthetic_rig(num_joints=70))
    data = folder / "data"
    data.mkdir()
    for name, source, edit in [
        ("creature.fbx", "source", None),
        ("creature.dae", "source", None),
        ("half_weights.fbx", "source", halve_the_first_weights),
        ("no_skin.fbx", "source", remove_the_armature),
        ("many_joints.fbx", "many", None),
    ]:
        blender_scene(folder / f"{source}.glb", edit)
        export(data / name)
    good = (data / "creature.fbx").read_bytes()
    (data / "corrupt.fbx").write_bytes(good[: len(good) // 3])
    (data / "corrupt.dae").write_text((data / "creature.dae").read_text()[:2000])
    (data / "empty.dae").write_text("<COLLADA/>\n")  # the importer accepts any XML
    (data / "model.xyz").write_text("not a model")
    return {"data": data, "mesh": (vertices, faces, rig)}


@pytest.mark.parametrize("name", ["creature.fbx", "creature.dae"])
def test_blender_files_read_back_to_the_same_rig(files, name):
    vertices, faces, rig = files["mesh"]
    mesh = read_rigged(files["data"] / name, 0.01)
    assert sorted(mesh.rig.names) == sorted(rig.names)
    order = [mesh.rig.names.index(n) for n in rig.names]  # ours -> theirs
    frame = Frame.of(vertices)
    np.testing.assert_allclose(frame.to_unit(mesh.rig.joints[order]), frame.to_unit(rig.joints), atol=1e-4)
    parent_names = [mesh.rig.names[p] if p >= 0 else None for p in mesh.rig.parents[order]]
    assert parent_names == [rig.names[p] if p >= 0 else None for p in rig.parents]
    # Blender splits vertices at face corners; each read vertex sits on one of ours
    distance, nearest = cKDTree(vertices).query(mesh.vertices)
    assert distance.max() < 1e-4 / frame.scale and set(nearest) == set(range(len(vertices)))
    np.testing.assert_allclose(mesh.rig.weights[:, order], rig.weights[nearest], atol=1e-4)
    if name.endswith(".fbx"):  # Blender's FBX exporter adds a leaf bone at each chain's end
        assert mesh.notes == ["pruned 2 helper bones without skin weight: head_end, arm.L_end"]
    else:
        assert mesh.notes == []


EXPECTED = {
    "corrupt.fbx": "Blender could not read it (Error:",
    "corrupt.dae": "Blender could not read it (Error: Parsing errors in Document",
    "empty.dae": "Blender found nothing in it (not a DAE scene?)",
    "half_weights.fbx": "mesh 'mesh': skin weights of vertex 0 sum to 0.5000, not 1",
    "no_skin.fbx": "no skinned mesh (not a rigged asset)",
    "many_joints.fbx": "70 joints, more than the limit of 64",
    "model.xyz": "unknown format '.xyz'",
}


def test_bad_files_are_one_line_each_and_the_rest_converted(files, tmp_path, capsys):
    inputs = [files["data"], files["data"] / "model.xyz"]  # an unknown format is reported when named
    assert rig_data(["convert", *map(str, inputs), "--out", str(tmp_path / "out")]) == 0
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    status = {e["source"]: (e["status"], e.get("reason", "")) for e in report["assets"]}
    assert status.pop("creature.fbx")[0] == status.pop("creature.dae")[0] == "kept"
    assert set(status) == set(EXPECTED)
    for name, reason in EXPECTED.items():
        assert status[name][0] == "dropped" and status[name][1].startswith(reason), (name, status[name])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert sum(line.startswith(str(files["data"])) for line in err.splitlines()) == len(EXPECTED)
