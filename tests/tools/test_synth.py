"""The procedural rigged-asset generator (data_tools.synth): validity, meshes, skins, shards,
and the variety it draws (poses, clothing, accessories, thin parts) at its stated rates."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from data_tools.synth import CATEGORIES, generate_asset, run_synth
from data_tools.synth.generate import BUILDERS, category_of, description, generate_draft
from data_tools.synth.meshing import MIN_RADIUS_VOXELS, pieces
from data_tools.synth.skinning import lineage, segment_distances
from rig_lightning.io.shards import decode_sample
from rig_lightning.rig import MAX_JOINTS, children_of

ORGANIC = [c for c in CATEGORIES if c != "articulated"]
PER_CATEGORY = 2
DRAWS = 150  # skeletons per category drawn by the builders alone (no meshing: a few ms each)
# the joint counts each kind of asset can have, as the builders' docstrings and
# docs/synthetic_data.md state them
JOINT_RANGES = {
    "humanoid": (21, 64),
    "quadruped": (26, 64),
    "bird": (34, 54),
    "bat": (36, 45),
    "fish": (12, 43),
    "octopus": (35, 59),
    "squid": (38, 58),
    "insect": (35, 59),
    "spider": (37, 49),
    "scorpion": (51, 63),
    "snake": (11, 64),
    "desk_lamp": (6, 7),
    "cabinet": (5, 13),
    "robot_arm": (7, 10),
    "vehicle": (5, 12),
}


@pytest.fixture(scope="module")
def drafts() -> dict:
    """A few assets of every category with the bodies and solids they were made from
    (generated once for the module)."""
    return {c: [generate_draft(11, i, c) for i in range(PER_CATEGORY)] for c in CATEGORIES}


@pytest.fixture(scope="module")
def assets(drafts) -> dict:
    return {c: [draft.asset for draft in drawn] for c, drawn in drafts.items()}


@pytest.fixture(scope="module")
def bodies() -> dict:
    """DRAWS skeletons of every category, as the builders draw them before meshing."""
    return {c: [BUILDERS[c](np.random.default_rng([900, draw])) for draw in range(DRAWS)] for c in CATEGORIES}


def _first_drafts(category: str, wanted, count: int = 1, seed: int = 12) -> list:
    """Drafts of the first `count` indices of `seed` whose first draw satisfies `wanted(body)`
    (a test of what the builder drew, so finding them costs no meshing)."""
    found = []
    for index in range(400):
        if wanted(BUILDERS[category](np.random.default_rng([seed, index, 0]))):
            found.append(generate_draft(seed, index, category))
            if len(found) == count:
                return found
    raise AssertionError(f"no {category} of seed {seed} has what the test needs")


@pytest.fixture(scope="module")
def dressed() -> list:
    """Humanoids in clothes and with props, rigid shells (helmet, belt) and sitting or
    crouching; animals with a collar or a saddle."""

    def kinds(body):
        return {item.kind for item in body.items}

    return (
        _first_drafts("humanoid", lambda b: {"shirt", "trousers"} <= kinds(b))
        + _first_drafts("humanoid", lambda b: kinds(b) & {"robe", "skirt"} and kinds(b) & {"belt", "helmet"})
        + _first_drafts(
            "humanoid", lambda b: kinds(b) & {"sword", "staff"} and kinds(b) & {"hat", "backpack", "shield"}
        )
        + _first_drafts("humanoid", lambda b: b.pose in ("sit", "crouch") and kinds(b))
        + _first_drafts("quadruped", lambda b: kinds(b) & {"collar", "saddle"})
    )


THIN = {
    "humanoid": "cape",
    "quadruped": "whiskers",
    "avian": "wings",
    "marine": "barbels",
    "insectoid": "antennae",
    "serpent": "tongue",
}


@pytest.fixture(scope="module")
def thin() -> list:
    """One asset with each kind of thin part: a cape, whiskers, a bat's wing membranes,
    barbels, antennae, a forked tongue."""
    return [
        _first_drafts(
            c, lambda b, f=feature, c=c: f in b.features() and (c != "avian" or b.variant == "bat")
        )[0]
        for c, feature in THIN.items()
    ]


def _edges(faces: np.ndarray) -> np.ndarray:
    return np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])


def _count(names: list[str], pattern: str) -> int:
    return sum(re.fullmatch(pattern, name) is not None for name in names)


def test_categories_cover_the_paper_and_cycle():
    assert set(CATEGORIES) == {
        "humanoid",
        "quadruped",
        "avian",
        "marine",
        "insectoid",
        "articulated",
        "serpent",
    }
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
        "humanoid": _count(names, r"[lr]_(hip|knee|ankle|shoulder|elbow|wrist)") == 12
        and fingers in (0, 2, 3, 4, 5),
        "quadruped": _count(names, r"[lr]_(hind|front)_toe_end") == 4,
        "bird": _count(names, r"[lr]_wing_end") == 2 and _count(names, r"l_toe_\d_end") in (2, 3, 4),
        "bat": _count(names, r"[lr]_wing_wrist") == 2
        and _count(names, r"l_wing_finger_\d_end") in (3, 4)
        and _count(names, r"[lr]_foot_end") == 2,
        "fish": "tail_fin_end" in names and _count(names, r"[lr]_pectoral_fin_end") == 2,
        "octopus": _count(names, r"arm_\d_end") == 8 and _count(names, r"tentacle_\d_end") == 0,
        "squid": _count(names, r"arm_\d_end") == 8 and _count(names, r"tentacle_\d_end") == 2,
        "insect": _count(names, r"[lr]_leg_\d_end") == 6 and _count(names, r"[lr]_antenna_end") == 2,
        "spider": _count(names, r"[lr]_leg_\d_end") == 8,
        "scorpion": _count(names, r"[lr]_leg_\d_end") == 8
        and _count(names, r"[lr]_claw_(upper|lower)_end") == 4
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
            assert left == {name[2:] for name in body.names if name.startswith("r_")}, (
                body.variant,
                body.names,
            )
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
            bones.append(
                np.linalg.norm(joints[child] - joints[parents[child]], axis=1).mean() / np.linalg.norm(extent)
            )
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


def _check_pieces(draft) -> None:
    """The body is one closed piece; every other piece is wholly a loose item (clothing, a
    prop) and every joint is inside the body's piece."""
    asset, labels = draft.asset, draft.solid.labels
    piece = pieces(asset.vertices, asset.faces)
    body_pieces = np.unique(piece[labels == 0])
    assert len(body_pieces) == 1
    for other in set(np.unique(piece)) - set(body_pieces):
        assert (labels[piece == other] > 0).all()
    mesh = trimesh.Trimesh(asset.vertices, asset.faces, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    body_faces = piece[asset.faces[:, 0]] == body_pieces[0]
    alone = trimesh.Trimesh(asset.vertices, asset.faces[body_faces], process=False)
    inside = alone.contains(asset.rig.joints)
    assert inside.all(), [asset.rig.names[k] for k in np.flatnonzero(~inside)]


@pytest.mark.parametrize("category", CATEGORIES)
def test_meshes_are_closed_in_the_metric_frame_with_the_body_in_one_piece(drafts, category):
    for draft in drafts[category]:
        asset = draft.asset
        assert 2000 <= len(asset.vertices) <= 10000
        low, high = asset.vertices.min(0), asset.vertices.max(0)
        np.testing.assert_allclose((low + high) / 2, 0, atol=1e-5)
        assert abs((high - low).max() - 1) < 1e-5
        _check_pieces(draft)


def test_clothes_and_loose_accessories_are_separate_pieces(dressed):
    """Dressed characters: closed meshes whose body is one piece, its clothes and props loose."""
    separate = 0
    for draft in dressed:
        _check_pieces(draft)
        piece = pieces(draft.asset.vertices, draft.asset.faces)
        separate += len(np.unique(piece)) > 1
        for layer in range(1, len(draft.solid.layers.items) + 1):
            assert (draft.solid.labels == layer).sum() > 0  # no item was lost
    assert separate == len(dressed)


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
        assert (weights >= 0).all() and not ((weights > 0) & (weights < 1e-2)).any()
        assert (weights > 0).sum(1).mean() < 10


@pytest.mark.parametrize("category", ORGANIC)
def test_creature_weights_are_smooth_and_follow_the_bones(drafts, category):
    for draft in drafts[category]:
        asset, body = draft.asset, draft.solid.labels == 0
        weights, rig = asset.rig.weights, asset.rig
        edges = _edges(asset.faces)
        jump = np.abs(weights[edges[:, 0]] - weights[edges[:, 1]]).sum(1)
        # one-hot weights jump by 2 across every seam; blended ones never do
        assert jump.mean() < 0.25 and np.percentile(jump, 99) < 0.7 and jump.max() < 1.5
        # on the body, the dominant joint is mostly the parent of the nearest bone (it moves that bone)
        child = np.flatnonzero(rig.parents >= 0)
        nearest = segment_distances(
            asset.vertices[body].astype(float),
            rig.joints[rig.parents[child]].astype(float),
            rig.joints[child].astype(float),
        ).argmin(1)
        assert (rig.parents[child][nearest] == weights[body].argmax(1)).mean() > 0.75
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
        draft = generate_draft(2026, index, category)
        _check_pieces(draft)
        assert (
            trimesh.Trimesh(draft.asset.vertices, draft.asset.faces, process=False)
            .contains(draft.asset.rig.joints)
            .all()
        )


def test_articulated_objects_are_skinned_rigidly(assets):
    for asset in assets["articulated"]:
        assert ((asset.rig.weights == 0) | (asset.rig.weights == 1)).all()


def test_rigid_accessories_are_one_hot_on_the_joint_that_carries_them(dressed):
    seen = set()
    for draft in dressed:
        weights, labels = draft.asset.rig.weights, draft.solid.labels
        for layer, item in enumerate(draft.solid.layers.items, 1):
            if item.owner is None:
                continue
            seen.add(item.kind)
            rows = weights[labels == layer]
            assert len(rows) and (rows[:, item.owner] == 1).all() and (rows.sum(1) == 1).all(), item.kind
            # the vertices labelled with it lie on it (an independent check of the labels)
            part_values = draft.solid.layers.evaluate(draft.solid.vertices[labels == layer])[1][layer]
            assert np.abs(part_values).max() < draft.solid.step
    assert {"belt", "collar", "saddle", "sword", "staff", "hat", "helmet", "backpack", "shield"} & seen >= {
        "sword"
    } | (seen - {"eyeballs"})


def test_clothing_is_skinned_smoothly_like_the_body_under_it(dressed):
    """Cloth vertices blend as the body does (small jumps across edges) and carry nearly the
    weights of the nearest body vertex: its dominant joint, or one at most two bones away."""
    cloth_kinds = set()
    for draft in dressed:
        asset, labels = draft.asset, draft.solid.labels
        weights, related = asset.rig.weights, lineage(asset.rig.parents, 2)
        body = np.flatnonzero(labels == 0)
        tree = cKDTree(asset.vertices[body])
        for layer, item in enumerate(draft.solid.layers.items, 1):
            if item.owner is not None:
                continue
            cloth_kinds.add(item.kind)
            rows = np.flatnonzero(labels == layer)
            assert (weights[rows] < 1).any(1).mean() > 0.5  # blended, not rigid
            inside = np.isin(_edges(asset.faces), rows).all(1)
            edges = _edges(asset.faces)[inside]
            jump = np.abs(weights[edges[:, 0]] - weights[edges[:, 1]]).sum(1)
            assert jump.mean() < 0.25 and np.percentile(jump, 99) < 0.7, item.kind
            nearest = body[tree.query(asset.vertices[rows])[1]]
            assert np.abs(weights[rows] - weights[nearest]).sum(1).mean() < 0.9, item.kind
            assert related[weights[rows].argmax(1), weights[nearest].argmax(1)].mean() > 0.8, item.kind
    assert {"shirt", "trousers"} <= cloth_kinds and cloth_kinds & {"robe", "skirt"}


@pytest.mark.parametrize("group", ["dressed", "thin"])
def test_every_joint_is_inside_dressed_posed_and_thin_assets(request, group):
    for draft in request.getfixturevalue(group):
        asset = draft.asset
        inside = trimesh.Trimesh(asset.vertices, asset.faces, process=False).contains(asset.rig.joints)
        assert inside.all(), (asset.extra["variant"], [asset.rig.names[k] for k in np.flatnonzero(~inside)])


def test_thin_parts_are_meshed_as_thin_as_the_grid_allows(thin):
    """Capes, whiskers, wing membranes, barbels, antennae and tongues: each has parts at the
    thinnest radius the mesher keeps (or thinner, thickened to it), and nearly all of those
    have mesh vertices on them (a few lie buried where the feature joins the body)."""
    for draft, feature in zip(thin, THIN.values()):
        solid = draft.solid
        floor = MIN_RADIUS_VOXELS * solid.step
        tagged = [i for i, tag in enumerate(draft.body.tags) if tag == feature]
        thinnest = [i for i in tagged if _radius(draft.body.parts[i]) <= floor]
        assert thinnest, feature
        meshed = [(np.abs(solid.part_distances[i]) < solid.step).any() for i in thinnest]
        assert np.mean(meshed) >= 0.7, (feature, np.mean(meshed))


def _radius(part) -> float:
    """The thinnest radius of a capsule or a thickened triangle (inf for other shapes)."""
    if hasattr(part, "ra"):
        return min(part.ra, part.rb)
    return getattr(part, "radius", np.inf)


# The rates docs/synthetic_data.md states, by category: a label is "pose:NAME", "clothing:NAME"
# (the outfit), an accessory or a feature. Budget checks (no room left for wings, horns) and
# outfit substitutions (sitting characters wear no robes) make a few rates slightly lower.
RATES = {
    "humanoid": {
        "pose:t_pose": 0.15,
        "pose:a_pose": 0.25,
        "pose:arms_down": 0.15,
        "pose:relaxed": 0.2,
        "pose:bent_spine": 0.08,
        "pose:crouch": 0.09,
        "pose:sit": 0.08,
        "clothing:none": 0.45,
        "hat": 0.12,
        "helmet": 0.08,
        "backpack": 0.12,
        "sword": 0.1,
        "staff": 0.05,
        "shield": 0.1,
        "belt": 0.12,
        "eyeballs": 0.15,
        "ears": 0.2,
        "horns": 0.12,
        "wings": 0.08,
        "cape": 0.1,
        "tail or thin_tail": 0.25,
    },
    "quadruped": {
        "pose:stand": 0.3,
        "pose:walk": 0.35,
        "pose:crouch": 0.15,
        "pose:sit": 0.2,
        "ears": 0.55,
        "horns": 0.3,
        "whiskers": 0.25,
        "eyeballs": 0.25,
        "wings": 0.12,
        "tail or thin_tail": 0.85,
        "collar": 0.1,
        "saddle": 0.1,
    },
    "avian": {"variant:bat": 0.3, "eyeballs": 0.3},
    "marine": {"variant:fish": 0.6, "barbels": 0.6 * 0.25, "eyeballs": 0.6 * 0.4, "pose:turn": 0.6 * 0.15},
    "insectoid": {
        "pose:stand": 0.6,
        "pose:crouch": 0.25,
        "pose:raised_front": 0.15,
        "horns": 0.5 * 0.25,
        "thin_legs": 0.3 * 0.4,
    },
    "serpent": {
        "pose:slither": 0.5,
        "pose:rearing": 0.3,
        "pose:coiled": 0.2,
        "hood": 0.5 * 0.3,
        "tongue": 0.3,
        "horns": 0.1,
        "eyeballs": 0.3,
    },
}


def _has(body, label: str) -> bool:
    meta = description(body)
    if ":" in label:
        key, value = label.split(":")
        return (body.variant if key == "variant" else meta[key]) == value
    return any(name in meta["accessories"] + meta["features"] for name in label.split(" or "))


@pytest.mark.parametrize("category", list(RATES))
def test_variety_turns_up_at_the_stated_rates(bodies, category):
    for label, rate in RATES[category].items():
        seen = np.mean([_has(body, label) for body in bodies[category]])
        spread = 4 * np.sqrt(rate * (1 - rate) / len(bodies[category]))  # four standard deviations
        assert rate - spread - 0.02 <= seen <= rate + spread, (category, label, seen, rate)


def test_meta_records_pose_clothing_accessories_and_features(drafts, dressed):
    for draft in [d for drawn in drafts.values() for d in drawn] + dressed:
        extra, items = draft.asset.extra, draft.body.items
        assert json.loads(json.dumps(extra)) == extra
        assert isinstance(extra["pose"], str) and isinstance(extra["clothing"], str)
        assert extra["accessories"] == [item.kind for item in items if item.owner is not None]
        cloth = [item.kind for item in items if item.owner is None]
        assert extra["clothing"] == ("_".join(cloth) or "none")
        assert extra["features"] == sorted(set(draft.body.tags) - {""})


def _angle(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


def test_rest_poses_shape_the_skeleton(bodies):
    """The pose names what the joints show: arms level in a T-pose and hanging when down, thighs
    forward when sitting, knees folded when crouching, the spine leaning when bent; quadrupeds
    raise the chest to sit; coiled snakes wind at least one full turn."""

    def at(body, name):
        return np.asarray(body.positions[body.names.index(name)])

    checked = set()
    for body in bodies["humanoid"]:
        shoulder, elbow, wrist = (at(body, f"l_{n}") for n in ("shoulder", "elbow", "wrist"))
        arm = np.linalg.norm(elbow - shoulder) + np.linalg.norm(wrist - elbow)
        drop = (shoulder[1] - wrist[1]) / arm
        hip, knee, ankle = (at(body, f"l_{n}") for n in ("hip", "knee", "ankle"))
        thigh = unit_vector(knee - hip)
        pose = body.pose
        checked.add(pose)
        assert {
            "t_pose": drop < 0.25,
            "arms_down": drop > 0.7,
            "sit": thigh[2] > 0.85,
            "crouch": _angle(knee - hip, ankle - knee) > 80,
            "bent_spine": _angle(at(body, "neck") - at(body, "pelvis"), np.array([0, 1, 0])) > 20,
        }.get(pose, True), (pose, drop)
    assert {"t_pose", "arms_down", "sit", "crouch", "bent_spine"} <= checked
    rises = {}
    for body in bodies["quadruped"]:
        back = at(body, f"spine_{sum(n.startswith('spine_') for n in body.names)}") - at(body, "pelvis")
        rises.setdefault(body.pose == "sit", []).append(90 - _angle(back, np.array([0, 1, 0])))
    assert np.median(rises[True]) > 25 and abs(np.median(rises[False])) < 8
    for body in bodies["serpent"]:
        if body.pose == "coiled":
            spine = np.asarray(body.positions)[
                [k for k, n in enumerate(body.names) if n.startswith("spine_") or n == "tail_end"]
            ]
            heading = np.unwrap(np.arctan2(*np.diff(spine[:, [0, 2]], axis=0).T[::-1]))
            assert abs(heading[-1] - heading[0]) > 2 * np.pi * 0.9


def unit_vector(vector: np.ndarray) -> np.ndarray:
    return vector / np.linalg.norm(vector)


def test_run_synth_writes_readable_shards_independent_of_workers(tmp_path):
    import webdataset as wds

    num = 9
    index = run_synth(tmp_path / "a", num=num, seed=3, shard_size=4, workers=2)
    assert index == json.loads((tmp_path / "a" / "index.json").read_text())
    assert sum(split["num_samples"] for split in index["splits"].values()) == num
    decoded = {}
    for split in index["splits"].values():
        urls = [str(tmp_path / "a" / shard) for shard in split["shards"]]
        samples = (
            [decode_sample(s) for s in wds.WebDataset(urls, shardshuffle=False, empty_check=False)]
            if urls
            else []
        )
        assert len(samples) == split["num_samples"]
        for asset in samples:
            asset.rig.validate(num_vertices=len(asset.vertices), max_joints=MAX_JOINTS)
            decoded[asset.key] = asset
    assert sorted(decoded) == [f"synth_3_{i:06d}" for i in range(num)]
    assert {a.category for a in decoded.values()} == set(CATEGORIES)

    assert run_synth(tmp_path / "b", num=num, seed=3, shard_size=4, workers=1) == index
    for split in index["splits"].values():
        urls = [str(tmp_path / "b" / shard) for shard in split["shards"]]
        for sample in wds.WebDataset(urls, shardshuffle=False, empty_check=False) if urls else []:
            asset = decode_sample(sample)
            np.testing.assert_array_equal(asset.vertices, decoded[asset.key].vertices)
            np.testing.assert_array_equal(asset.rig.weights, decoded[asset.key].rig.weights)
