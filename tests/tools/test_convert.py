"""`rig-data convert` (data_tools/convert.py): a folder of good and bad files, the report, the shards."""

import io
import json
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
import webdataset as wds

import data_tools.convert as convert
from data_tools.convert import FilterRules, find_inputs, run_convert
from rig_lightning.io.gltf_writer import top_influences, write_gltf
from rig_lightning.io.rignet import write_rig_info
from rig_lightning.io.shards import decode_sample
from rig_lightning.rig import Frame, Rig

FIXTURES = Path(__file__).parents[1] / "fixtures" / "khronos"


def creature(num_joints=4, shift=(0.0, 0.0, 0.0), scale=1.0):
    """A capsule (102 vertices, 200 faces) with a chain of joints on its axis, in its own units."""
    mesh = trimesh.creation.capsule(height=1.0, radius=0.2, count=[10, 10])
    vertices = np.asarray(mesh.vertices) * scale + np.asarray(shift) * scale
    joints = np.stack([np.zeros(num_joints), np.zeros(num_joints), np.linspace(-0.45, 0.45, num_joints)], 1)
    joints = joints * scale + np.asarray(shift) * scale
    distance = np.linalg.norm(vertices[:, None] - joints[None], axis=2) / scale
    weights = np.exp(-distance / 0.1)
    weights /= weights.sum(1, keepdims=True)
    rig = Rig(joints, np.arange(num_joints) - 1, [f"bone_{k}" for k in range(num_joints)], weights)
    return vertices.astype(np.float32), mesh.faces, rig


def write_obj(path: Path, vertices, faces):
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in np.asarray(vertices).tolist()]
    path.write_text("\n".join(lines + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]) + "\n")


def write_pair(obj: Path, rig_file: Path, vertices, faces, rig, edit=None):
    """A RigNet obj + rig file; `edit(text)` damages the rig file."""
    write_obj(obj, vertices, faces)
    rig_file.parent.mkdir(parents=True, exist_ok=True)
    write_rig_info(rig_file, rig)
    if edit:
        rig_file.write_text(edit(rig_file.read_text()))


def write_glb(path: Path, vertices, faces, rig):
    path.parent.mkdir(parents=True, exist_ok=True)
    write_gltf(path, vertices, faces, rig)


def read_shards(out: Path) -> dict:
    assets = {}
    for tar in sorted(out.glob("*.tar")):
        for sample in wds.WebDataset(str(tar), shardshuffle=False):
            asset = decode_sample(sample)
            assets[asset.key] = asset
    return assets


def assert_same_rig_in_metric_frame(asset, vertices, faces, rig, weights):
    frame = Frame.of(vertices)
    np.testing.assert_allclose(asset.vertices, frame.to_unit(vertices), atol=1e-6)
    np.testing.assert_array_equal(asset.faces, faces)
    np.testing.assert_allclose(asset.rig.joints, frame.to_unit(rig.joints), atol=1e-5)
    np.testing.assert_array_equal(asset.rig.parents, rig.parents)
    np.testing.assert_allclose(asset.rig.weights, weights, atol=1e-6)
    assert asset.rig.names == rig.names
    np.testing.assert_allclose(asset.extra["original_center"], frame.center, atol=1e-6)
    np.testing.assert_allclose(asset.extra["original_scale"], frame.scale, rtol=1e-6)
    assert asset.feature_size.shape == (rig.num_joints,) and (asset.feature_size > 0).all()


def top4(weights):
    ids, values = top_influences(weights)
    dense = np.zeros_like(weights)
    for slot in range(4):
        dense[np.arange(len(ids)), ids[:, slot]] += values[:, slot]
    return dense


@pytest.fixture(scope="module")
def converted(tmp_path_factory):
    """One conversion of a folder holding every kind of good and bad input."""
    root = tmp_path_factory.mktemp("convert")
    data = root / "data"
    good = creature()
    cm = creature(scale=100.0, shift=(1.0, 2.0, 3.0))  # centimetres, off-centre
    write_glb(data / "good" / "creature.glb", *good)
    (data / "good" / "creature.meta.json").write_text(
        json.dumps({"category": "quadruped", "license": "CC-BY-4.0"})
    )
    write_glb(data / "other" / "creature.glb", *cm)
    write_pair(data / "rignet" / "obj" / "7.obj", data / "rignet" / "rig_info" / "7.txt", *good)
    write_pair(data / "loose" / "bird.obj", data / "loose" / "bird_rig.txt", *cm)
    # bad inputs, one problem each
    (data / "bad").mkdir()
    (data / "bad" / "corrupt.glb").write_bytes(b"glTF\x02\x00\x00\x00 not really" * 10)
    (data / "bad" / "truncated.glb").write_bytes((data / "good" / "creature.glb").read_bytes()[:3000])
    write_pair(
        data / "rignet" / "obj" / "8.obj",
        data / "rignet" / "rig_info" / "8.txt",
        *good,
        edit=lambda t: t.replace("skin 5 bone_0", "skin 5 arm_l"),
    )
    write_pair(
        data / "rignet" / "obj" / "9.obj",
        data / "rignet" / "rig_info" / "9.txt",
        *good,
        edit=lambda t: t.replace(
            "root bone_0", "root bone_0\njoints x 0 0 0\njoints y 0 0 0\nhier x y\nhier y x"
        ),
    )
    write_pair(
        data / "rignet" / "obj" / "10.obj",
        data / "rignet" / "rig_info" / "10.txt",
        *good,
        edit=lambda t: t.replace("hier bone_1 bone_2\n", ""),
    )
    write_pair(data / "bad" / "nan.obj", data / "bad" / "nan_rig.txt", *good)
    nan_obj = (data / "bad" / "nan.obj").read_text().splitlines()
    (data / "bad" / "nan.obj").write_text("\n".join(["v nan 0 0"] + nan_obj[1:]) + "\n")
    write_pair(
        data / "bad" / "weights.obj",
        data / "bad" / "weights_rig.txt",
        *good,
        edit=lambda t: t.replace("skin 3 ", "skin 3 bone_3 0.5 ", 1),
    )
    (data / "bad" / "empty.obj").write_text("# nothing\n")
    (data / "bad" / "empty_rig.txt").write_text((data / "rignet" / "rig_info" / "7.txt").read_text())
    write_obj(data / "rignet" / "obj" / "11.obj", good[0], good[1])  # no rig file
    (data / "rignet" / "rig_info" / "12.txt").write_text("joints a 0 0 0\nroot a\n")  # no obj
    write_pair(data / "big" / "many.obj", data / "big" / "many_rig.txt", *creature(num_joints=70))
    write_glb(
        data / "misaligned" / "outside.glb",
        good[0],
        good[1],
        Rig(good[2].joints + [0.6, 0, 0], good[2].parents, good[2].names, good[2].weights),
    )
    tiny = trimesh.creation.box()
    write_glb(
        data / "tiny" / "box.glb",
        tiny.vertices,
        tiny.faces,
        Rig(np.zeros((1, 3)), [-1], ["root"], np.ones((8, 1))),
    )
    (data / "notes.txt").write_text("not an asset, not reported")
    out = root / "out"
    report = run_convert([data], out, shard_size=4)
    return {"data": data, "out": out, "report": report, "good": good, "cm": cm}


def entry(report, suffix):
    matches = [e for e in report["assets"] if e["input"].endswith(suffix)]
    assert len(matches) == 1, (suffix, [e["input"] for e in report["assets"]])
    return matches[0]


EXPECTED_DROPS = {
    "bad/corrupt.glb": "not a readable glTF/GLB file",
    "bad/truncated.glb": "(truncated?)",
    "rignet/obj/8.obj": "8.txt:",
    "rignet/obj/9.obj": "cycle: following the parents of joint 'x' never reaches the root",
    "rignet/obj/10.obj": "several roots: joint 'bone_2' has no parent",
    "bad/nan.obj": "vertex 0 has a non-finite coordinate",
    "bad/weights.obj": "skin weights of vertex 3 sum to 1.5000, not 1",
    "bad/empty.obj": "the mesh has no vertices",
    "rignet/obj/11.obj": "no rig file",
    "rignet/rig_info/12.txt": "a rig file without its obj",
    "big/many.obj": "70 joints, more than the limit of 64",
    "misaligned/outside.glb": "skeleton not aligned with the mesh: joint 'bone_0' lies",
    "tiny/box.glb": "too simple: 8 vertices and 12 faces",
}
EXPECTED_KEPT = ["good/creature.glb", "other/creature.glb", "rignet/obj/7.obj", "loose/bird.obj"]


def test_every_input_is_reported(converted):
    report = converted["report"]
    assert report["num_found"] == len(EXPECTED_DROPS) + len(EXPECTED_KEPT) == len(report["assets"])
    assert report["num_kept"] == len(EXPECTED_KEPT) and sum(report["splits"].values()) == len(EXPECTED_KEPT)
    assert json.loads((converted["out"] / "report.json").read_text()) == report
    for suffix, reason in EXPECTED_DROPS.items():
        found = entry(report, suffix)
        assert found["status"] == "dropped" and reason in found["reason"], (suffix, found["reason"])
        assert "internal error" not in found["reason"]
    for suffix in EXPECTED_KEPT:
        assert entry(report, suffix)["status"] == "kept", entry(report, suffix)


def test_drop_reasons_name_file_and_line(converted):
    unknown = entry(converted["report"], "rignet/obj/8.obj")
    rig_file = Path(unknown["rig_file"])
    line = next(
        n for n, text in enumerate(rig_file.read_text().splitlines(), 1) if text.startswith("skin 5 ")
    )
    assert unknown["reason"] == f"{rig_file}:{line}: skin line names unknown joint 'arm_l'"
    big = entry(converted["report"], "big/many.obj")
    assert (big["num_joints"], big["num_vertices"], big["num_faces"]) == (70, 102, 200)


def test_drops_are_printed_to_stderr(tmp_path, capsys):
    (tmp_path / "broken.glb").write_bytes(b"nope")
    write_pair(tmp_path / "obj" / "1.obj", tmp_path / "rig_info" / "1.txt", *creature())
    report = run_convert([tmp_path], tmp_path / "out")
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(f"{tmp_path / 'broken.glb'}: not a readable glTF/GLB file")
    assert [e["status"] for e in report["assets"]] == ["dropped", "kept"]


class Terminal(io.StringIO):
    """A stderr that says it is a terminal, where tqdm draws its bar."""

    def isatty(self) -> bool:
        return True


def test_a_terminal_gets_a_progress_bar_and_whole_drop_lines(tmp_path, monkeypatch):
    (tmp_path / "broken.glb").write_bytes(b"nope")
    write_pair(tmp_path / "obj" / "1.obj", tmp_path / "rig_info" / "1.txt", *creature())
    monkeypatch.setattr(sys, "stderr", Terminal())
    report = run_convert([tmp_path], tmp_path / "out")
    text = sys.stderr.getvalue()
    assert "convert: 100%" in text and "| 2/2 [" in text  # the total is the number of inputs found
    lines = [part.split("\r")[-1] for part in text.split("\n")]  # what the terminal shows
    assert any(line.startswith(f"{tmp_path / 'broken.glb'}: not a readable glTF/GLB file") for line in lines)
    assert [e["status"] for e in report["assets"]] == ["dropped", "kept"]
    assert len(read_shards(tmp_path / "out")) == 1


def test_shards_hold_the_same_rigs_in_the_metric_frame(converted):
    report, assets = converted["report"], read_shards(converted["out"])
    keys = {entry(report, suffix)["key"] for suffix in EXPECTED_KEPT}
    assert keys == set(assets) == {"creature", "creature_2", "7", "bird"}
    vertices, faces, rig = converted["good"]
    first = assets[entry(report, "good/creature.glb")["key"]]
    assert_same_rig_in_metric_frame(first, vertices, faces, rig, top4(rig.weights))
    assert (first.category, first.license, first.source) == ("quadruped", "CC-BY-4.0", "good/creature.glb")
    cm_vertices, cm_faces, cm_rig = converted["cm"]
    assert_same_rig_in_metric_frame(
        assets[entry(report, "other/creature.glb")["key"]],
        cm_vertices,
        cm_faces,
        cm_rig,
        top4(cm_rig.weights),
    )
    assert_same_rig_in_metric_frame(assets["7"], vertices, faces, rig, rig.weights)
    bird = assets["bird"]
    assert_same_rig_in_metric_frame(bird, cm_vertices, cm_faces, cm_rig, cm_rig.weights)
    assert (bird.category, bird.license, bird.source) == ("unknown", "unknown", "loose/bird.obj")
    # centimetres and metres land on the same metric-frame asset
    np.testing.assert_allclose(bird.rig.joints, assets["7"].rig.joints, atol=1e-5)


def test_weights_within_tolerance_are_renormalised_and_noted(tmp_path):
    vertices, faces, rig = creature()
    obj, rig_file = tmp_path / "w.obj", tmp_path / "w_rig.txt"
    write_pair(obj, rig_file, vertices, faces, rig)
    lines = rig_file.read_text().splitlines()
    index = next(i for i, line in enumerate(lines) if line.startswith("skin 4 "))
    lines[index] = "skin 4 bone_0 0.6 bone_1 0.395"  # sums to 0.995: within the tolerance 0.01
    rig_file.write_text("\n".join(lines) + "\n")
    report = run_convert([tmp_path], tmp_path / "out")
    (found,) = report["assets"]
    assert found["status"] == "kept"
    assert any("renormalised the skin weights of 1 of 102 vertices" in note for note in found["notes"])
    np.testing.assert_allclose(read_shards(tmp_path / "out")["w"].rig.weights.sum(1), 1, atol=1e-6)


def test_explicit_files_and_missing_paths(tmp_path):
    vertices, faces, rig = creature()
    write_pair(tmp_path / "obj" / "3.obj", tmp_path / "rig_info" / "3.txt", vertices, faces, rig)
    write_glb(tmp_path / "a.glb", vertices, faces, rig)
    (tmp_path / "mesh.ply").write_text("ply")
    inputs = [
        tmp_path / "rig_info" / "3.txt",
        tmp_path / "a.glb",
        tmp_path / "a.glb",
        tmp_path / "mesh.ply",
        tmp_path / "missing.glb",
    ]
    found = {c.path.name: c for c in find_inputs(inputs)}
    assert set(found) == {"3.obj", "a.glb", "mesh.ply", "missing.glb"}  # a.glb once, 3.txt through its obj
    assert found["3.obj"].rig_path == tmp_path / "rig_info" / "3.txt" and found["3.obj"].problem is None
    assert found["mesh.ply"].problem.startswith("unknown format '.ply' (reads .glb, .gltf")
    assert found["missing.glb"].problem == "no such file or folder"
    report = run_convert(inputs, tmp_path / "out")
    assert [e["status"] for e in report["assets"]].count("kept") == 2


def test_a_bug_in_one_asset_does_not_stop_the_rest(tmp_path, monkeypatch, capsys):
    vertices, faces, rig = creature()
    write_glb(tmp_path / "a.glb", vertices, faces, rig)
    write_glb(tmp_path / "b.glb", vertices, faces, rig)
    real = convert.feature_size
    calls = []

    def flaky(*args):
        calls.append(1)
        if len(calls) == 1:
            raise ZeroDivisionError("boom")
        return real(*args)

    monkeypatch.setattr(convert, "feature_size", flaky)
    report = run_convert([tmp_path], tmp_path / "out")
    assert [e["status"] for e in report["assets"]] == ["dropped", "kept"]
    assert report["assets"][0]["reason"] == "internal error (a bug): ZeroDivisionError: boom"
    assert "Traceback" in capsys.readouterr().err


def test_khronos_samples(tmp_path):
    """The real sample files: too simple for the default rules, kept when the minimum is lowered."""
    report = run_convert([FIXTURES], tmp_path / "default")
    assert {e["source"]: e["status"] for e in report["assets"]} == {
        "RiggedSimple.gltf": "dropped",
        "SimpleSkin.gltf": "dropped",
    }
    assert all(e["reason"].startswith("too simple") for e in report["assets"])
    report = run_convert([FIXTURES], tmp_path / "relaxed", rules=FilterRules(min_vertices=8, min_faces=8))
    assert report["num_kept"] == 2
    simple = read_shards(tmp_path / "relaxed")["RiggedSimple"]
    np.testing.assert_allclose(simple.rig.joints[:, 2], [-4.18033 / 9.150154, 0.006747 / 9.150154], atol=1e-5)


def test_a_joint_inside_overlapping_closed_pieces_is_inside():
    """Two overlapping closed spheres (many real meshes are unions of parts): a point in the
    overlap crosses two surfaces on its way out, yet it lies inside the mesh."""
    a, b = (trimesh.creation.icosphere(3, 1.0).apply_translation([x, 0, 0]) for x in (-0.5, 0.5))
    mesh = trimesh.util.concatenate([a, b])
    joints = np.array([[0, 0, 0], [1.2, 0, 0], [3, 0, 0]], float)
    np.testing.assert_allclose(
        convert.joints_outside(mesh.vertices, mesh.faces, joints), [0, 0, 1.5], atol=0.01
    )


def with_ground_root(rig: Rig, at, children=(0,)) -> Rig:
    """The rig under a new weightless root joint `ground` at `at`, the parent of the old joints
    `children` (the old root among them)."""
    parents = np.concatenate([[-1], np.asarray(rig.parents) + 1])
    parents[np.asarray(children) + 1] = 0
    weights = np.concatenate([np.zeros((len(rig.weights), 1)), rig.weights], 1)
    return Rig(np.vstack([at, rig.joints]), parents, ["ground"] + rig.names, weights)


def test_a_weightless_ground_root_is_pruned(tmp_path):
    """How most game rigs stand: a root at the floor, 0.3 below the capsule's bottom (0.21 in the
    metric frame, past the 0.05 tolerance), no weight, the hips its one child. Pruned and noted;
    the same root with a second child, or inside the mesh, stays and is judged as before."""
    vertices, faces, rig = creature()
    write_glb(tmp_path / "game.glb", vertices, faces, with_ground_root(rig, [0, 0, -1.0]))
    two_children = with_ground_root(rig, [0, 0, -1.0], children=(0, 2))
    write_glb(tmp_path / "two_children.glb", vertices, faces, two_children)
    write_glb(tmp_path / "inside.glb", vertices, faces, with_ground_root(rig, [0, 0, -0.6]))
    report = run_convert([tmp_path], tmp_path / "out")
    game, inside, two = (entry(report, name) for name in ("game.glb", "inside.glb", "two_children.glb"))
    assert game["status"] == "kept" and game["num_joints"] == 4
    assert game["notes"] == [
        "pruned the root 'ground' (0.214 outside): no skin weight, outside the mesh (metric frame), "
        "one child; 'bone_0' is the root"
    ]
    game_asset = read_shards(tmp_path / "out")["game"]
    assert_same_rig_in_metric_frame(game_asset, vertices, faces, rig, top4(rig.weights))
    assert two["status"] == "dropped" and "joint 'ground' lies 0.214 outside it" in two["reason"]
    assert inside["status"] == "kept" and inside["num_joints"] == 5 and inside["notes"] == []


def test_a_format_whose_reader_is_missing_names_what_to_install(tmp_path, monkeypatch):
    import importlib.util

    from rig_lightning.io import assimp, blender

    find_spec = importlib.util.find_spec
    monkeypatch.setattr(  # bpy not installed
        importlib.util, "find_spec", lambda name, *args: None if name == "bpy" else find_spec(name, *args)
    )
    monkeypatch.setattr(assimp, "tool", lambda: None)
    (tmp_path / "hero.fbx").write_bytes(b"Kaydara FBX Binary  \x00")
    (tmp_path / "grunt.smd").write_text("version 1\n")
    report = run_convert([tmp_path], tmp_path / "out")
    assert {e["source"]: e["reason"] for e in report["assets"]} == {
        "grunt.smd": f"reading assimp needs assimp: {assimp.INSTALL}",
        "hero.fbx": f"reading fbx needs bpy: {blender.INSTALL}",
    }
