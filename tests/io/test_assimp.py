"""Assimp's formats (rig_lightning/io/assimp.py): a Valve SMD written here from a synthetic rig
reads back to the same rig; more than 4 weights per vertex are cut to the 4 largest with a note;
a damaged file is one error naming it.

Runs where the `assimp` tool is installed (the [assimp] extra, or Debian's assimp-utils).
"""

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from rig_lightning.io import assimp
from rig_lightning.io.gltf_writer import top_influences
from rig_lightning.io.mesh import RigFileError
from rig_lightning.io.readers import read_rigged
from rig_lightning.rig import Rig

pytestmark = [
    pytest.mark.assimp,
    pytest.mark.skipif(not assimp.found(), reason="needs the assimp tool (the [assimp] extra)"),
]


def chain_rig(num_joints: int, influences: int):
    """A capsule (102 vertices) with a chain of joints on its axis, off the origin, each vertex
    weighted on its `influences` nearest joints."""
    mesh = trimesh.creation.capsule(height=1.0, radius=0.2, count=[10, 10])
    shift = np.array([0.1, 0.2, 0.3])
    vertices = np.asarray(mesh.vertices) + shift
    joints = np.linspace([0, 0, -0.45], [0, 0, 0.45], num_joints) + shift
    weights = np.exp(-np.linalg.norm(vertices[:, None] - joints[None], axis=2) / 0.1)
    weights[np.arange(len(weights))[:, None], np.argsort(-weights, 1)[:, influences:]] = 0
    weights /= weights.sum(1, keepdims=True)
    names = [f"bone_{k}" for k in range(num_joints)]
    return vertices, mesh.faces, Rig(joints, np.arange(num_joints) - 1, names, weights)


def write_smd(path, vertices, faces, rig):
    """Valve's SMD: bones with parents, the bind pose as each bone's offset from its parent (no
    rotation), and triangles whose corners name their heaviest bone and list their bone links
    (Assimp 6.0 loses a link to a lighter parent bone)."""
    lines = ["version 1", "nodes"]
    lines += [f'{k} "{name}" {parent}' for k, (name, parent) in enumerate(zip(rig.names, rig.parents))]
    lines += ["end", "skeleton", "time 0"]
    for k, parent in enumerate(rig.parents):
        x, y, z = rig.joints[k] - (rig.joints[parent] if parent >= 0 else 0)
        lines.append(f"{k} {x:.9g} {y:.9g} {z:.9g} 0 0 0")
    lines += ["end", "triangles"]
    for face in faces:
        lines.append("skin")
        for v in face:
            bones = np.flatnonzero(rig.weights[v] > 0)
            links = " ".join(f"{b} {rig.weights[v, b]:.9g}" for b in bones)
            x, y, z = vertices[v]
            main = bones[np.argmax(rig.weights[v, bones])]  # the corner's parent bone: its heaviest
            lines.append(f"{main} {x:.9g} {y:.9g} {z:.9g} 0 0 1 0 0 {len(bones)} {links}")
    path.write_text("\n".join(lines + ["end"]) + "\n")


def read_back(tmp_path, num_joints, influences):
    vertices, faces, rig = chain_rig(num_joints, influences)
    write_smd(tmp_path / "chain.smd", vertices, faces, rig)
    mesh = read_rigged(tmp_path / "chain.smd")
    _, nearest = cKDTree(vertices).query(mesh.vertices)
    return mesh, rig, nearest


def test_an_smd_reads_back_to_the_same_rig(tmp_path):
    mesh, rig, nearest = read_back(tmp_path, num_joints=5, influences=3)
    assert mesh.rig.names == rig.names and mesh.notes == []
    np.testing.assert_array_equal(mesh.rig.parents, rig.parents)
    np.testing.assert_allclose(mesh.rig.joints, rig.joints, atol=1e-6)
    np.testing.assert_allclose(mesh.rig.weights, rig.weights[nearest], atol=1e-6)


def test_more_than_four_weights_keep_the_largest_with_a_note(tmp_path):
    mesh, rig, nearest = read_back(tmp_path, num_joints=8, influences=6)
    ids, values = top_influences(rig.weights)
    top = np.zeros_like(rig.weights)
    np.put_along_axis(top, ids, values, axis=1)
    np.testing.assert_allclose(mesh.rig.weights, top[nearest], atol=1e-6)
    removed = 2 * 3 * 200  # 2 of 6 links at each corner of the 200 triangles (SMD lists corners)
    assert mesh.notes == [
        f"kept the 4 largest skin weights of each vertex (Assimp removed {removed} smaller ones)"
    ]


def test_a_damaged_file_is_one_error(tmp_path):
    (tmp_path / "broken.x").write_text("garbage")
    with pytest.raises(RigFileError) as caught:
        read_rigged(tmp_path / "broken.x")
    assert str(caught.value) == f"{tmp_path / 'broken.x'}: Assimp: Failed to load file: XFile is too small."
