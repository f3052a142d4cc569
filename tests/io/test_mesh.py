"""Meshes from files and the shared error/weight rules (rig_lightning/io/mesh.py)."""

import pickle

import numpy as np
import pytest
import trimesh

from rig_lightning.io.mesh import (
    RigFileError,
    _parse_obj_lines,
    _parse_triangle_obj,
    check_mesh,
    load_mesh,
    read_obj,
    settle_weight_sums,
)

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


def test_fast_obj_reader_agrees_with_the_line_reader(tmp_path):
    # a textured sphere as trimesh writes it: `f a/b/c` triangles, `vt`/`vn` lines
    sphere = trimesh.creation.icosphere(subdivisions=2)
    sphere.visual = trimesh.visual.TextureVisuals(uv=sphere.vertices[:, :2] * 0.5 + 0.5)
    text = trimesh.exchange.obj.export_obj(sphere, include_normals=True, include_texture=True)
    assert "/" in text.split("\nf ", 1)[1].splitlines()[0]  # faces with uv/normal ids
    for variant in (text, text.replace("\n", "\r\n"), "  " + text.replace("\nv ", "\n\tv  ")):
        fast = _parse_triangle_obj(variant)
        assert fast is not None
        for got, expected in zip(fast, _parse_obj_lines(variant, "x.obj")):
            np.testing.assert_array_equal(got, expected)
    assert len(fast[0]) == len(sphere.vertices) and len(fast[1]) == len(sphere.faces)


@pytest.mark.parametrize(
    "text",
    [
        OBJ_WITH_SEAMS,  # a quad and negative ids
        "v 0 0 0\nv 1 0 0\nv\xa00 1 0\nf 1 2 3\n",  # a no-break space str.split splits on
        "v 0 0 0\rv 1 0 0\rv 0 1 0\rf 1 2 3\r",  # old Mac line ends
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3x\n",  # malformed: the line reader names the line
    ],
)
def test_fast_obj_reader_leaves_other_files_to_the_line_reader(text):
    assert _parse_triangle_obj(text) is None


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
