"""MakeHuman MPFB2 rigs (rig_lightning/io/mpfb.py), on a tiny data folder written here."""

import json

import numpy as np
import pytest

from rig_lightning.io.mesh import RigFileError
from rig_lightning.io.mpfb import read_mpfb

# body: a quad (vertices 0-3) split into 2 triangles; helpers: a joint cube (4-5) and a proxy (6)
OBJ = """v 0 0 0
v 1 0 0
v 1 2 0
v 0 2 0
v 0.4 1.0 0
v 0.6 1.2 0
v 5 5 5
g body
f 1 2 3 4
g joint-spine
f 5 6 5
g helper-skirt
f 7 7 7
"""
RIG = {
    "hips": {"head": {"strategy": "MEAN", "vertex_indices": [0, 1]}, "parent": ""},
    "spine": {"head": {"strategy": "CUBE", "cube_name": "joint-spine"}, "parent": "hips"},
    "neck": {"head": {"strategy": "VERTEX", "vertex_index": 3}, "parent": "spine"},
}
WEIGHTS = {
    "hips": [[0, 1.0], [1, 1.0], [6, 1.0]],
    "spine": [[2, 0.5], [3, 0.5]],
    "neck": [[2, 0.5], [3, 0.5]],
}


def data_folder(tmp_path, rig=RIG, weights=WEIGHTS):
    (tmp_path / "3dobjs").mkdir(parents=True)
    (tmp_path / "3dobjs" / "base.obj").write_text(OBJ)
    rigs = tmp_path / "rigs" / "standard"
    rigs.mkdir(parents=True)
    (rigs / "rig.tiny.json").write_text(json.dumps({"bones": rig}))
    (rigs / "weights.tiny.json").write_text(json.dumps({"license": "CC0", "weights": weights}))
    return rigs / "weights.tiny.json"


def test_heads_by_strategy_parents_and_body_only(tmp_path):
    mesh = read_mpfb(data_folder(tmp_path))
    assert mesh.rig.names == ["hips", "spine", "neck"]
    np.testing.assert_array_equal(mesh.rig.parents, [-1, 0, 1])
    np.testing.assert_allclose(mesh.rig.joints, [(0.5, 0, 0), (0.5, 1.1, 0), (0, 2, 0)])
    np.testing.assert_allclose(mesh.rig.weights, [[1, 0, 0], [1, 0, 0], [0, 0.5, 0.5], [0, 0.5, 0.5]])
    assert mesh.vertices.shape == (4, 3) and mesh.faces.tolist() == [[0, 1, 2], [0, 2, 3]]
    assert mesh.notes == ["left out the 3 vertices of the helper geometry (kept group 'body')"]


def test_unknown_parent_strategy_and_missing_rig(tmp_path):
    rig = {**RIG, "neck": {**RIG["neck"], "parent": "chest"}}
    with pytest.raises(RigFileError, match="bone 'neck' has the unknown parent 'chest'"):
        read_mpfb(data_folder(tmp_path / "a", rig=rig))
    rig = {**RIG, "neck": {"head": {"strategy": "XYZ"}, "parent": "spine"}}
    with pytest.raises(RigFileError, match="head strategy 'XYZ' is not read"):
        read_mpfb(data_folder(tmp_path / "b", rig=rig))
    weights = data_folder(tmp_path / "c")
    (weights.parent / "rig.tiny.json").unlink()
    with pytest.raises(RigFileError, match="rig.tiny.json: not a readable JSON file"):
        read_mpfb(weights)
