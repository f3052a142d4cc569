"""The procedural rigged-asset generator (data_tools.synth): validity, meshes, skins, shards."""
from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from data_tools.synth import CATEGORIES, generate_asset, run_synth
from data_tools.synth.generate import category_of
from data_tools.synth.skinning import segment_distances
from rig_lightning.io.shards import decode_sample
from rig_lightning.rig import MAX_JOINTS, children_of

ORGANIC = [c for c in CATEGORIES if c != "articulated"]
PER_CATEGORY = 2


@pytest.fixture(scope="module")
def assets() -> dict:
    """A few assets of every category (generated once for the module)."""
    return {c: [generate_asset(11, i, c) for i in range(PER_CATEGORY)] for c in CATEGORIES}


def _edges(faces: np.ndarray) -> np.ndarray:
    return np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])


def test_categories_cover_the_paper_and_cycle():
    assert set(CATEGORIES) == {"humanoid", "quadruped", "avian", "marine", "insectoid", "articulated", "serpent"}
    assert {category_of(i) for i in range(len(CATEGORIES))} == set(CATEGORIES)


def test_same_seed_and_index_give_identical_arrays():
    a, b = generate_asset(5, 3), generate_asset(5, 3)
    assert a.key == b.key == "synth_5_000003"
    for name in ("vertices", "faces", "feature_size"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    np.testing.assert_array_equal(a.rig.joints, b.rig.joints)
    np.testing.assert_array_equal(a.rig.parents, b.rig.parents)
    np.testing.assert_array_equal(a.rig.weights, b.rig.weights)
    assert a.rig.names == b.rig.names


def test_other_seeds_and_indices_differ():
    base = generate_asset(5, 3, "quadruped")
    for other in (generate_asset(6, 3, "quadruped"), generate_asset(5, 4, "quadruped")):
        assert other.key != base.key
        assert other.vertices.shape != base.vertices.shape or not np.allclose(other.vertices, base.vertices)


@pytest.mark.parametrize("category", CATEGORIES)
def test_rigs_are_valid(assets, category):
    for asset in assets[category]:
        rig = asset.rig
        rig.validate(num_vertices=len(asset.vertices), max_joints=MAX_JOINTS)
        assert 5 <= rig.num_joints <= MAX_JOINTS
        assert (rig.parents < np.arange(rig.num_joints)).all()  # parents first
        assert len(set(rig.names)) == rig.num_joints and not any(n.startswith("joint_") for n in rig.names)
        assert (asset.category, asset.source, asset.license) == (category, "synthetic", "CC0")
        assert asset.feature_size.shape == (rig.num_joints,) and (asset.feature_size > 0).all()
        assert {"original_center", "original_scale"} <= set(asset.extra)


@pytest.mark.parametrize("category", CATEGORIES)
def test_meshes_are_closed_single_surfaces_in_the_metric_frame(assets, category):
    for asset in assets[category]:
        assert 2000 <= len(asset.vertices) <= 10000
        low, high = asset.vertices.min(0), asset.vertices.max(0)
        np.testing.assert_allclose((low + high) / 2, 0, atol=1e-5)
        assert abs((high - low).max() - 1) < 1e-5
        mesh = trimesh.Trimesh(asset.vertices, asset.faces, process=False)
        assert mesh.is_watertight and mesh.is_winding_consistent
        assert mesh.body_count == 1 and mesh.volume > 0


@pytest.mark.parametrize("category", CATEGORIES)
def test_no_interior_faces(assets, category):
    """Every face is on the outer surface: just outside it along its normal is outside the
    solid, just inside is inside (a face buried where parts overlap fails the first)."""
    rng = np.random.default_rng(0)
    for asset in assets[category]:
        mesh = trimesh.Trimesh(asset.vertices, asset.faces, process=False)
        faces = rng.choice(len(asset.faces), 300, replace=False)
        offset = 0.05 * mesh.edges_unique_length.mean()
        centres, normals = mesh.triangles_center[faces], mesh.face_normals[faces]
        assert not mesh.contains(centres + offset * normals).any()
        assert mesh.contains(centres - offset * normals).mean() > 0.95


@pytest.mark.parametrize("category", CATEGORIES)
def test_every_joint_is_inside_its_mesh(assets, category):
    for asset in assets[category]:
        mesh = trimesh.Trimesh(asset.vertices, asset.faces, process=False)
        inside = mesh.contains(asset.rig.joints)
        assert inside.all(), [asset.rig.names[k] for k in np.flatnonzero(~inside)]


@pytest.mark.parametrize("category", CATEGORIES)
def test_weights_are_normalised_and_sparse(assets, category):
    for asset in assets[category]:
        weights = asset.rig.weights
        np.testing.assert_allclose(weights.sum(1), 1, atol=1e-5)
        assert (weights >= 0).all() and not ((weights > 0) & (weights < 1e-3)).any()
        assert (weights > 0).sum(1).mean() < 10


@pytest.mark.parametrize("category", ORGANIC)
def test_creature_weights_are_smooth_and_follow_the_bones(assets, category):
    for asset in assets[category]:
        weights, rig = asset.rig.weights, asset.rig
        edges = _edges(asset.faces)
        jump = np.abs(weights[edges[:, 0]] - weights[edges[:, 1]]).sum(1)
        # one-hot weights jump by 2 across every seam; blended ones never do
        assert jump.mean() < 0.25 and np.percentile(jump, 99) < 0.7 and jump.max() < 1.5
        # the dominant joint is mostly the parent of the nearest bone (it moves that bone)
        child = np.flatnonzero(rig.parents >= 0)
        nearest = segment_distances(asset.vertices.astype(float), rig.joints[rig.parents[child]].astype(float),
                                    rig.joints[child].astype(float)).argmin(1)
        assert (rig.parents[child][nearest] == weights.argmax(1)).mean() > 0.75
        # end effectors (leaves) own no geometry in creatures
        leaves = [k for k, kids in enumerate(children_of(rig.parents)) if not kids]
        assert weights[:, leaves].sum() == 0


def test_articulated_objects_are_skinned_rigidly(assets):
    for asset in assets["articulated"]:
        assert ((asset.rig.weights == 0) | (asset.rig.weights == 1)).all()


def test_run_synth_writes_readable_shards_independent_of_workers(tmp_path):
    import webdataset as wds

    num = 9
    index = run_synth(tmp_path / "a", num=num, seed=3, shard_size=4, workers=2)
    assert index == json.loads((tmp_path / "a" / "index.json").read_text())
    assert sum(split["num_samples"] for split in index["splits"].values()) == num
    decoded = {}
    for split in index["splits"].values():
        urls = [str(tmp_path / "a" / shard) for shard in split["shards"]]
        samples = [decode_sample(s) for s in wds.WebDataset(urls, shardshuffle=False, empty_check=False)] if urls else []
        assert len(samples) == split["num_samples"]
        for asset in samples:
            asset.rig.validate(num_vertices=len(asset.vertices), max_joints=MAX_JOINTS)
            decoded[asset.key] = asset
    assert sorted(decoded) == [f"synth_3_{i:06d}" for i in range(num)]
    assert {a.category for a in decoded.values()} == set(CATEGORIES)

    assert run_synth(tmp_path / "b", num=num, seed=3, shard_size=4, workers=1) == index
    for split in index["splits"].values():
        urls = [str(tmp_path / "b" / shard) for shard in split["shards"]]
        for sample in (wds.WebDataset(urls, shardshuffle=False, empty_check=False) if urls else []):
            asset = decode_sample(sample)
            np.testing.assert_array_equal(asset.vertices, decoded[asset.key].vertices)
            np.testing.assert_array_equal(asset.rig.weights, decoded[asset.key].rig.weights)
