"""0 A.D. PMD models with skeleton XML (rig_lightning/io/pmd.py), on tiny files written here."""

import struct

import numpy as np
import pytest

from rig_lightning.io.mesh import RigFileError
from rig_lightning.io.pmd import read_pmd
from rig_lightning.io.readers import format_of, read_rigged

CHAIN_XML = """<skeletons>
  <standard_skeleton title="chain" id="Chain">
    <bone name="root"><bone name="mid"><bone name="tip"/></bone></bone>
  </standard_skeleton>
</skeletons>"""
# the same three bones, but 'tip' hangs from 'root'
FORK_XML = """<skeletons>
  <standard_skeleton title="fork" id="Fork">
    <bone name="root"><bone name="mid"/><bone name="tip"/></bone>
  </standard_skeleton>
</skeletons>"""

# 'root' and 'tip' both without a parent
FOREST_XML = """<skeletons>
  <standard_skeleton title="forest" id="Forest">
    <bone name="root"><bone name="mid"/></bone><bone name="tip"/>
  </standard_skeleton>
</skeletons>"""

REST = [(0.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 2.0, 0.0)]  # bones up the y axis


def pmd_bytes(vertices, faces, blends, rest, version=4, num_uvs=1) -> bytes:
    """A PMD: `blends` is per vertex a list of (bone, weight)."""
    body = struct.pack("<I", len(vertices)) + (struct.pack("<I", num_uvs) if version >= 4 else b"")
    for position, blend in zip(vertices, blends):
        bones = [b for b, _ in blend] + [0xFF] * (4 - len(blend))
        weights = [w for _, w in blend] + [0.0] * (4 - len(blend))
        body += struct.pack("<3f3f", *position, 0, 1, 0) + struct.pack("<2f", 0.5, 0.5) * num_uvs
        body += struct.pack("<4B4f", *bones, *weights)
    body += struct.pack("<I", len(faces)) + b"".join(struct.pack("<3H", *f) for f in faces)
    body += struct.pack("<I", len(rest)) + b"".join(struct.pack("<3f4f", *t, 0, 0, 0, 1) for t in rest)
    if version >= 2:
        body += struct.pack("<I", 0)  # no prop points
    return b"PSMD" + struct.pack("<II", version, len(body)) + body


def column():
    """A 3-high column of 8 vertices: 4 at y=0 on bone 0, 4 at y=2 split between bones 1 and 2."""
    square = [(-0.2, 0, -0.2), (0.2, 0, -0.2), (0.2, 0, 0.2), (-0.2, 0, 0.2)]
    vertices = [(x, y, z) for (x, _, z) in square for y in (0,)] + [(x, 2.0, z) for (x, _, z) in square]
    faces = [(0, 1, 5), (0, 5, 4), (1, 2, 6), (1, 6, 5), (2, 3, 7), (2, 7, 6), (3, 0, 4), (3, 4, 7)]
    blends = [[(0, 1.0)]] * 4 + [[(1, 0.25), (2, 0.75)]] * 4
    return vertices, faces, blends


def mod(tmp_path, skeletons: dict[str, str]):
    """A mod folder with art/skeletons/<name>.xml and art/meshes/skeletal/."""
    (tmp_path / "art" / "skeletons").mkdir(parents=True)
    for name, text in skeletons.items():
        (tmp_path / "art" / "skeletons" / f"{name}.xml").write_text(text)
    meshes = tmp_path / "art" / "meshes" / "skeletal"
    meshes.mkdir(parents=True)
    return meshes


def test_reads_bones_weights_and_hierarchy(tmp_path):
    path = mod(tmp_path, {"chain": CHAIN_XML}) / "column.dae.cached.pmd"
    path.write_bytes(pmd_bytes(*column(), REST))
    mesh = read_rigged(path)  # registered by suffix
    assert format_of(path).name == "0ad-pmd"
    assert mesh.rig.names == ["root", "mid", "tip"]
    np.testing.assert_array_equal(mesh.rig.parents, [-1, 0, 1])
    np.testing.assert_allclose(mesh.rig.joints, REST)
    np.testing.assert_allclose(mesh.rig.weights[0], [1, 0, 0])
    np.testing.assert_allclose(mesh.rig.weights[5], [0, 0.25, 0.75])
    assert mesh.vertices.shape == (8, 3) and mesh.faces.shape == (8, 3)
    assert any("'Chain'" in note and "the only one" in note for note in mesh.notes)


@pytest.mark.parametrize("version", [1, 3])
def test_older_versions_have_one_uv_pair(tmp_path, version):
    path = mod(tmp_path, {"chain": CHAIN_XML}) / "column.pmd"
    path.write_bytes(pmd_bytes(*column(), REST, version=version))
    np.testing.assert_allclose(read_pmd(path).rig.joints, REST)


def test_same_bone_count_chooses_by_name_then_by_bone_length(tmp_path):
    meshes = mod(tmp_path, {"chain": CHAIN_XML, "fork": FORK_XML})
    (meshes / "fork_model.pmd").write_bytes(pmd_bytes(*column(), REST))
    (meshes / "column.pmd").write_bytes(pmd_bytes(*column(), REST))
    named = read_pmd(meshes / "fork_model.pmd")
    np.testing.assert_array_equal(named.rig.parents, [-1, 0, 0])  # the name wins over length
    assert any("named like the model" in note for note in named.notes)
    # no name shared: the chain's bones add up to 2, the fork's to 1 + 2 = 3
    shortest = read_pmd(meshes / "column.pmd")
    np.testing.assert_array_equal(shortest.rig.parents, [-1, 0, 1])
    assert any("'Chain'" in note and "the shortest" in note for note in shortest.notes)


def test_unweighted_bone_is_pruned_and_several_roots_rejected(tmp_path):
    meshes = mod(tmp_path, {"chain": CHAIN_XML})
    vertices, faces, blends = column()
    (meshes / "two.pmd").write_bytes(pmd_bytes(vertices, faces, [[(0, 1.0)]] * 4 + [[(1, 1.0)]] * 4, REST))
    mesh = read_pmd(meshes / "two.pmd")
    assert mesh.rig.names == ["root", "mid"]
    assert any("pruned 1 helper bones without skin weight: tip" in note for note in mesh.notes)
    meshes = mod(tmp_path / "forest", {"forest": FOREST_XML})
    (meshes / "forest.pmd").write_bytes(pmd_bytes(vertices, faces, [[(0, 1.0)]] * 4 + [[(2, 1.0)]] * 4, REST))
    with pytest.raises(RigFileError, match="several roots: 'root', 'tip'"):
        read_pmd(meshes / "forest.pmd")


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda data: b"Pmd " + data[4:], "not a 0 A.D. PMD"),
        (lambda data: data[:-20], "the header gives"),
        (lambda data: data[:12] + data[12:-20], "the header gives"),
    ],
)
def test_broken_files_name_the_problem(tmp_path, change, message):
    path = mod(tmp_path, {"chain": CHAIN_XML}) / "bad.pmd"
    path.write_bytes(change(pmd_bytes(*column(), REST)))
    with pytest.raises(RigFileError, match=message) as error:
        read_pmd(path)
    assert str(path) in str(error.value)


def test_truncated_body_bone_past_count_static_and_unmatched(tmp_path):
    meshes = mod(tmp_path / "mod", {"chain": CHAIN_XML})
    data = pmd_bytes(*column(), REST)
    cut = data[:-40]
    (meshes / "cut.pmd").write_bytes(cut[:8] + struct.pack("<I", len(cut) - 12) + cut[12:])
    with pytest.raises(RigFileError, match="truncated"):
        read_pmd(meshes / "cut.pmd")
    vertices, faces, _ = column()
    (meshes / "past.pmd").write_bytes(pmd_bytes(vertices, faces, [[(5, 1.0)]] * 8, REST))
    with pytest.raises(RigFileError, match="vertex 0 names a bone past the 3 bones"):
        read_pmd(meshes / "past.pmd")
    (meshes / "static.pmd").write_bytes(pmd_bytes(vertices, faces, [[]] * 8, []))
    with pytest.raises(RigFileError, match="no bones"):
        read_pmd(meshes / "static.pmd")
    (meshes / "four.pmd").write_bytes(pmd_bytes(vertices, faces, [[(0, 1.0)]] * 8, REST + [(0, 3, 0)]))
    with pytest.raises(RigFileError, match="4 bones, and no standard skeleton"):
        read_pmd(meshes / "four.pmd")
    alone = tmp_path / "elsewhere"
    alone.mkdir()
    (alone / "column.pmd").write_bytes(data)
    with pytest.raises(RigFileError, match="no art/skeletons folder above it"):
        read_pmd(alone / "column.pmd")
