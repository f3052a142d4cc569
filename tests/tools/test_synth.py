"""The procedural rigged-asset generator (data_tools.synth): validity, meshes, skins, shards."""
from __future__ import annotations

import json
import re

import numpy as np
import pytest
import trimesh

from data_tools.synth import CATEGORIES, generate_asset, run_synth
from data_tools.synth.generate import BUILDERS, category_of
from data_tools.synth.skinning import segment_distances
from rig_lightning.io.shards import decode_sample
from rig_lightning.rig import MAX_JOINTS, children_of

ORGANIC = [c for c in CATEGORIES if c != "articulated"]
PER_CATEGORY = 2
DRAWS = 60  # skeletons per category drawn by the builders alone (no meshing: a few ms each)
# the joint counts each kind of asset can have, as the builders' docstrings and
# docs/synthetic_data.md state them
JOINT_RANGES = {
    "humanoid": (21, 64), "quadruped": (26, 48), "bird": (38, 54), "fish": (12, 33),
    "octopus": (35, 59), "squid": (38, 58), "insect": (35, 57), "spider": (37, 49),
    "scorpion": (51, 63), "snake": (11, 60),
    "desk_lamp": (6, 7), "cabinet": (5, 13), "robot_arm": (7, 10), "vehicle": (5, 12),
}


@pytest.fixture(scope="module")
def assets() -> dict:
    """A few assets of every category (generated once for the module)."""
    return {c: [generate_asset(11, i, c) for i in range(PER_CATEGORY)] for c in CATEGORIES}


@pytest.fixture(scope="module")
def bodies() -> dict:
    """DRAWS skeletons of every category, as the builders draw them before meshing."""
    return {c: [BUILDERS[c](np.random.default_rng([900, draw])) for draw in range(DRAWS)] for c in CATEGORIES}


def _edges(faces: np.ndarray) -> np.ndarray:
    return np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])


def _count(names: list[str], pattern: str) -> int:
    return sum(re.fullmatch(pattern, name) is not None for name in names)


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


def test_joint_counts_span_5_to_64(bodies):
    counts = []
    for category, drawn in bodies.items():
        for body in drawn:
            low, high = JOINT_RANGES[body.variant]
            assert low <= len(body.names) <= high, (category, body.variant, len(body.names))
            counts.append(len(body.names))
        assert len({len(body.names) for body in drawn}) >= 5, category  # limb and segment counts vary
    assert min(counts) <= 6 and max(counts) >= 60 and max(counts) <= MAX_JOINTS


def _limbs_are_right(body) -> bool:
    """The limbs a creature of this kind has, counted by joint names."""
    names = body.names
    fingers = _count(names, r"l_(thumb|index|middle|ring|pinky)_1")
    checks = {
        "humanoid": _count(names, r"[lr]_(hip|knee|ankle|shoulder|elbow|wrist)") == 12 and fingers in (0, 3, 4, 5),
        "quadruped": _count(names, r"[lr]_(hind|front)_toe_end") == 4,
        "bird": _count(names, r"[lr]_wing_end") == 2 and _count(names, r"l_toe_\d_end") in (3, 4),
        "fish": "tail_fin_end" in names and _count(names, r"[lr]_pectoral_fin_end") == 2,
        "octopus": _count(names, r"arm_\d_end") == 8 and _count(names, r"tentacle_\d_end") == 0,
        "squid": _count(names, r"arm_\d_end") == 8 and _count(names, r"tentacle_\d_end") == 2,
        "insect": _count(names, r"[lr]_leg_\d_end") == 6 and _count(names, r"[lr]_antenna_end") == 2,
        "spider": _count(names, r"[lr]_leg_\d_end") == 8,
        "scorpion": _count(names, r"[lr]_leg_\d_end") == 8 and _count(names, r"[lr]_claw_(upper|lower)_end") == 4
        and "tail_end" in names,
        "snake": _count(names, r"spine_\d+") >= 7 and "tail_end" in names,
        "desk_lamp": {"base", "swivel", "shoulder", "head"} <= set(names),
        "cabinet": 4 <= _count(names, r"(door|drawer)_\d+") <= 12,
        "robot_arm": "flange" in names and 1 <= _count(names, r"wrist_\d") <= 3,
        "vehicle": _count(names, r"wheel_\d_[lr]") in (4, 6),
    }
    return checks[body.variant]


def test_every_kind_has_its_limbs_on_both_sides(bodies):
    variants = set()
    for category, drawn in bodies.items():
        for body in drawn:
            variants.add(body.variant)
            assert _limbs_are_right(body), (category, body.variant, body.names)
            left = {name[2:] for name in body.names if name.startswith("l_")}
            assert left == {name[2:] for name in body.names if name.startswith("r_")}, (body.variant, body.names)
    assert variants == set(JOINT_RANGES)  # every kind of asset turned up


def test_proportions_vary(bodies):
    """Within a category, the skeleton's bounding-box aspect and its bone lengths relative to
    its size differ from draw to draw."""
    for category, drawn in bodies.items():
        aspects, bones = [], []
        for body in drawn:
            joints, parents = np.asarray(body.positions), np.asarray(body.parents)
            extent = np.ptp(joints, 0)
            aspects.append(np.sort(extent)[:2] / extent.max())
            child = np.flatnonzero(parents >= 0)
            bones.append(np.linalg.norm(joints[child] - joints[parents[child]], axis=1).mean() / np.linalg.norm(extent))
        assert np.std(aspects, 0).min() > 0.03, category
        assert np.std(bones) / np.mean(bones) > 0.05, category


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
    solid, just inside is inside (a face buried where parts overlap fails the first). "Just"
    stops short of the next surface along the normal, as where two parts nearly touch the
    crack between them can be thinner than the step."""
    rng = np.random.default_rng(0)
    for asset in assets[category]:
        mesh = trimesh.Trimesh(asset.vertices, asset.faces, process=False)
        faces = rng.choice(len(asset.faces), 300, replace=False)
        centres, normals = mesh.triangles_center[faces], mesh.face_normals[faces]
        step = np.full(len(faces), 0.05 * mesh.edges_unique_length.mean())
        hits, ray, _ = mesh.ray.intersects_location(centres + 1e-6 * normals, normals, multiple_hits=False)
        gap = np.linalg.norm(hits - centres[ray], axis=1)
        step[ray] = np.minimum(step[ray], 0.5 * gap)
        assert not mesh.contains(centres + step[:, None] * normals).any()
        assert mesh.contains(centres - step[:, None] * normals).mean() > 0.95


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


@pytest.mark.parametrize("category", ORGANIC)
def test_creature_weights_blend_at_the_joints(assets, category):
    """At a joint inside a chain (an elbow, a knee, a spine segment) the skin is shared: the
    vertices nearest to it are not owned by one joint alone."""
    for asset in assets[category]:
        weights, rig = asset.rig.weights, asset.rig
        blended = []
        for joint, kids in enumerate(children_of(rig.parents)):
            if rig.parents[joint] >= 0 and len(kids) == 1:
                nearest = np.argsort(np.linalg.norm(asset.vertices - rig.joints[joint], axis=1))[:8]
                blended.append(weights[nearest].max(1).mean() < 0.9)
        assert len(blended) >= 5 and np.mean(blended) >= 0.95


@pytest.mark.slow
@pytest.mark.parametrize("category", CATEGORIES)
def test_more_seeds_give_closed_meshes_with_joints_inside(category):
    for index in range(3):
        asset = generate_asset(2026, index, category)
        mesh = trimesh.Trimesh(asset.vertices, asset.faces, process=False)
        assert mesh.is_watertight and mesh.body_count == 1 and mesh.volume > 0
        assert mesh.contains(asset.rig.joints).all(), (category, index)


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
