"""The Python API: three lines from a mesh to a rig."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

import rig_lightning
from rig_lightning.io.mesh import RigFileError
from rig_lightning.model import RigAnything
from rig_lightning.rig import check_tree


@pytest.fixture(scope="module")
def tiny():
    return RigAnything.from_preset("tiny").eval()


def capsule(scale: float = 1.0, shift=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    mesh = trimesh.creation.capsule(height=1.0, radius=0.3, count=[16, 16])
    mesh.apply_scale(scale)
    mesh.apply_translation(shift)
    return mesh


def test_three_lines_give_a_tree_and_per_vertex_weights_with_the_shipped_model():
    mesh = capsule()
    rig = rig_lightning.rig_mesh(mesh.vertices, mesh.faces)
    k = len(rig.joints)
    assert rig.joints.shape == (k, 3) and rig.parents.shape == (k,) and len(rig.names) == k
    assert check_tree(rig.parents) == 0 and np.all(rig.parents[1:] < np.arange(1, k))
    assert rig.skin_weights.shape == (len(mesh.vertices), k)
    np.testing.assert_allclose(rig.skin_weights.sum(1), 1.0, atol=1e-5)
    assert (rig.skin_weights >= 0).all() and ((rig.skin_weights > 0).sum(1) <= 4).all()


def test_joints_come_back_in_the_mesh_units_and_placement(tiny):
    """The network sees the mesh in its unit frame, so a scaled and moved copy gets the same
    skeleton, scaled and moved alike."""
    base = rig_lightning.rig_mesh(capsule().vertices, capsule().faces, model=tiny, seed=3)
    moved_mesh = capsule(scale=100.0, shift=(5.0, -2.0, 40.0))
    moved = rig_lightning.rig_mesh(moved_mesh.vertices, moved_mesh.faces, model=tiny, seed=3)
    np.testing.assert_array_equal(moved.parents, base.parents)
    np.testing.assert_allclose(moved.joints, base.joints * 100.0 + [5.0, -2.0, 40.0], rtol=1e-4, atol=1e-2)
    np.testing.assert_allclose(moved.skin_weights, base.skin_weights, atol=1e-4)


def test_the_seed_repeats_a_rig_and_max_joints_caps_it(tiny):
    mesh = capsule()
    first = rig_lightning.rig_mesh(mesh.vertices, mesh.faces, model=tiny, seed=1, max_joints=3)
    again = rig_lightning.rig_mesh(mesh.vertices, mesh.faces, model=tiny, seed=1, max_joints=3)
    assert 1 <= len(first.joints) <= 3
    np.testing.assert_array_equal(first.joints, again.joints)
    assert first.score == again.score


def test_a_model_path_loads_like_load_model(tmp_path, tiny):
    from rig_lightning.model_files import save_model

    save_model(tiny, tmp_path / "m")
    loaded = rig_lightning.load_model(str(tmp_path / "m"))
    mesh = capsule()
    by_path = rig_lightning.rig_mesh(mesh.vertices, mesh.faces, model=str(tmp_path / "m"), seed=2)
    by_object = rig_lightning.rig_mesh(mesh.vertices, mesh.faces, model=loaded, seed=2)
    np.testing.assert_array_equal(by_path.joints, by_object.joints)


def test_a_bad_mesh_is_one_clear_error(tiny):
    with pytest.raises(RigFileError, match="mesh"):
        rig_lightning.rig_mesh(np.zeros((3, 3)), np.array([[0, 1, 5]]), model=tiny)
