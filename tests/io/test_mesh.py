"""Meshes from files and the shared error/weight rules (rig_lightning/io/mesh.py)."""

import pickle

import numpy as np
import pytest
import trimesh

from rig_lightning.io.mesh import RigFileError, check_mesh, load_mesh, read_obj, settle_weight_sums

OBJ_WITH_SEAMS = """# uv seams, normals, materials, an unreferenced vertex, a quad and negative ids
mtllib missing.mtl
v 0 0 0
v 1 0 0
v 0 1 0
v 0 0 1
v 5 5 5
vt 0 0
vt 1 0
vt 0 1
vn 0 0 1
usemtl a
f 1/1/1 2/2/1 3/3/1
usemtl b
f 1/2/1 2/1/1 4/3/1 3/1/1
f -5 -4 -2
"""


def test_read_obj_keeps_the_order_of_v_lines(tmp_path):
    # trimesh would split seam vertices and drop vertex 5; rig files index the `v` lines
    path = tmp_path / "seams.obj"
    path.write_text(OBJ_WITH_SEAMS)
    vertices, faces = read_obj(path)
    np.testing.assert_array_equal(vertices, [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [5, 5, 5]])
    np.testing.assert_array_equal(faces, [[0, 1, 2], [0, 1, 3], [0, 3, 2], [0, 1, 3]])
    assert vertices.dtype == np.float32 and faces.dtype == np.int32


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "the mesh has no vertices"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\n", "the mesh has no faces"),
        ("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n", "vertex 2 has a non-finite coordinate"),
        ("v 0 0 0\nv 1 0 x\n", ":2: malformed vertex line"),
        ("v 0 0 0\nv 1 0\n", ":2: vertex line has fewer than 3 coordinates"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n", ":4: face line has fewer than 3 vertices"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", ":4: face line has vertex id 0"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n", "a face uses vertex 8, but the mesh has 3"),
    ],
)
def test_read_obj_bad_files_name_the_file(tmp_path, text, message):
    path = tmp_path / "bad.obj"
    path.write_text(text)
    with pytest.raises(RigFileError) as caught:
        read_obj(path)
    assert str(caught.value).startswith(str(path))
    assert message in str(caught.value)


def test_load_mesh_reads_other_formats(tmp_path):
    box = trimesh.creation.box()
    for suffix in ("ply", "stl", "off"):
        path = tmp_path / f"box.{suffix}"
        box.export(path)
        vertices, faces = load_mesh(path)
        assert len(faces) == 12 and faces.max() < len(vertices)
        np.testing.assert_allclose(np.abs(vertices).max(0), 0.5)


def test_load_mesh_errors(tmp_path):
    with pytest.raises(RigFileError, match="no such file"):
        load_mesh(tmp_path / "missing.ply")
    garbage = tmp_path / "garbage.ply"
    garbage.write_bytes(b"ply\nformat nonsense\n\x00\x01")
    with pytest.raises(RigFileError, match="garbage.ply: not a readable mesh"):
        load_mesh(garbage)


def test_check_mesh_and_error_pickles():
    with pytest.raises(RigFileError, match="no faces"):
        check_mesh(np.zeros((3, 3)), np.zeros((0, 3), int), "x.obj")
    error = RigFileError("a/b.txt", 7, "broken")
    assert str(error) == "a/b.txt:7: broken" and isinstance(error, ValueError)
    again = pickle.loads(pickle.dumps(error))
    assert (again.path, again.line, again.reason) == ("a/b.txt", 7, "broken")


def test_weight_sum_rule():
    notes = []
    weights = np.array([[0.5, 0.5], [0.6, 0.3995], [0.6, 0.395]])
    settled = settle_weight_sums(weights, "w.txt", 0.01, notes)
    np.testing.assert_allclose(settled.sum(1), 1, atol=1e-6)
    assert notes == ["renormalised the skin weights of 1 of 3 vertices (sums off by up to 0.0050)"]
    with pytest.raises(RigFileError, match=r"w.txt:12: skin weights of vertex 1 sum to 0.9500, not 1"):
        settle_weight_sums(np.array([[1.0, 0], [0.6, 0.35]]), "w.txt", 0.01, [], lines=np.array([11, 12]))
    with pytest.raises(RigFileError, match="sum to 0.9950"):  # tolerance 0 is strict
        settle_weight_sums(np.array([[0.6, 0.395]]), "w.txt", 0.0, [])
