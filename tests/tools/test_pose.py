"""`rig-data pose` (data_tools.pose): posed meshes checked against a hand-composed pose, the metric
frame, the input's layout, determinism, broken input reported, and the evaluation stream reads it."""

from __future__ import annotations

import io
import json
import sys
import tarfile

import numpy as np
import pytest
import webdataset as wds

from data_tools.__main__ import main
from data_tools.pose import POSE_FIELD, pose_asset, run_pose
from rig_lightning.data import EvalStream, ExampleConfig, resolve_datasets
from rig_lightning.data.examples import key_generator
from rig_lightning.io.shards import SPLITS, Asset, decode_sample, encode_sample
from rig_lightning.rig import Frame, Rig, bfs_order, random_rotations
from tests.data.data_assets import (
    broken_sample,
    chain_asset,
    make_asset,
    shard_of_keys,
    tree_skeleton,
    write_dataset,
    write_shard,
)

DFS = np.array([0, 1, 3, 4, 2, 5, 7, 6])  # the tree of data_assets depth first: parents first, not BFS


def tree_asset(one_hot: bool = False) -> Asset:
    """The 8-joint tree on a tube, stored depth first, with an original frame in its meta."""
    asset = make_asset("tree", *tree_skeleton())
    weights = asset.rig.weights
    if one_hot:  # every vertex moves with one joint only
        weights = np.eye(weights.shape[1], dtype=np.float32)[weights.argmax(1)]
    asset.rig = Rig(asset.rig.joints, asset.rig.parents, weights=weights).reordered(DFS)
    asset.feature_size = asset.feature_size[DFS]
    asset.extra = {"original_center": [1.0, 2.0, 3.0], "original_scale": 0.5, "pose": "rest"}
    return asset


def bone_lengths(rig: Rig) -> np.ndarray:
    child = np.flatnonzero(rig.parents >= 0)
    return np.linalg.norm(rig.joints[child] - rig.joints[rig.parents[child]], axis=1)


def read_dir(directory, split: str) -> dict[str, Asset]:
    assets = {}
    for shard in sorted(directory.glob(f"{split}-*.tar")):
        for sample in wds.WebDataset(str(shard), shardshuffle=False, empty_check=False):
            asset = decode_sample(sample)
            assets[asset.key] = asset
    return assets


def tar_contents(directory) -> dict[str, dict[str, bytes]]:
    """Every shard's members and their bytes (tar headers aside: they carry the write time)."""
    contents = {}
    for shard in sorted(directory.glob("*.tar")):
        with tarfile.open(shard) as tar:
            contents[shard.name] = {m.name: tar.extractfile(m).read() for m in tar.getmembers()}
    return contents


@pytest.fixture()
def dataset(tmp_path):
    """A dataset folder: train 4 (shards of 3 and 1), val 2, test 4 (3 and 1)."""
    directory = tmp_path / "in"
    write_dataset(directory, train=4, val=2, test=4)
    return directory


def test_a_vertex_weighted_to_one_joint_moves_with_that_joints_chain_of_rotations():
    asset = tree_asset(one_hot=True)
    posed = pose_asset(asset, seed=3, max_angle=45.0)
    rig = asset.rig
    # rotation i turns the i-th joint in BFS order; compose each joint's chain by hand, leaf to root
    rotation = np.empty((rig.num_joints, 3, 3))
    rotation[bfs_order(rig.parents)] = random_rotations(rig.num_joints, 45.0, key_generator(3, "tree"))

    def moved(point: np.ndarray, joint: int) -> np.ndarray:
        point = point.astype(np.float64)
        while joint >= 0:
            point = rotation[joint] @ (point - rig.joints[joint]) + rig.joints[joint]
            joint = int(rig.parents[joint])
        return point

    vertices = np.stack([moved(v, j) for v, j in zip(asset.vertices, rig.weights.argmax(1))])
    joints = np.stack([moved(p, k) for k, p in enumerate(rig.joints)])
    frame = Frame.of(vertices)
    assert np.abs(vertices - asset.vertices).max() > 0.05  # it did move
    np.testing.assert_allclose(posed.vertices, frame.to_unit(vertices), atol=1e-5)
    np.testing.assert_allclose(posed.rig.joints, frame.to_unit(joints), atol=1e-5)
    # the original frame now maps the posed asset in its own units to the stored one
    own = vertices / 0.5 + [1.0, 2.0, 3.0]
    center, scale = np.asarray(posed.extra["original_center"]), posed.extra["original_scale"]
    np.testing.assert_allclose((own - center) * scale, posed.vertices, atol=1e-5)


def test_bone_lengths_and_feature_sizes_scale_by_the_frames_factor_and_the_rest_is_kept():
    asset = tree_asset()
    posed = pose_asset(asset, seed=0, max_angle=45.0)
    factor = posed.extra["original_scale"] / asset.extra["original_scale"]
    assert abs(factor - 1) > 1e-3  # the pose changed the bounding box
    np.testing.assert_allclose(bone_lengths(posed.rig), factor * bone_lengths(asset.rig), rtol=1e-5)
    np.testing.assert_allclose(posed.feature_size, factor * asset.feature_size, rtol=1e-6)
    np.testing.assert_array_equal(posed.rig.parents, asset.rig.parents)  # stored order, not BFS
    np.testing.assert_array_equal(posed.rig.weights, asset.rig.weights)
    np.testing.assert_array_equal(posed.faces, asset.faces)
    assert posed.rig.names == asset.rig.names
    assert posed.extra["pose"] == "rest" and posed.extra[POSE_FIELD] == {"seed": 0, "max_angle": 45.0}


def test_a_zero_angle_gives_the_same_mesh_and_rig():
    asset = tree_asset()
    posed = pose_asset(asset, seed=0, max_angle=0.0)
    np.testing.assert_allclose(posed.vertices, asset.vertices, atol=1e-6)
    np.testing.assert_allclose(posed.rig.joints, asset.rig.joints, atol=1e-6)
    np.testing.assert_allclose(posed.feature_size, asset.feature_size, rtol=1e-5)


def test_the_copy_is_in_the_metric_frame_with_the_inputs_splits_shards_and_keys(dataset, tmp_path):
    out = tmp_path / "posed"
    result = run_pose(dataset, out, seed=0, max_angle=45.0)
    assert result["skipped"] == [] and result["splits"] == {"train": 4, "val": 2, "test": 4}
    assert json.loads((out / "index.json").read_text()) == json.loads((dataset / "index.json").read_text())
    for split in SPLITS:
        assert shard_of_keys(out, split) == shard_of_keys(dataset, split)
        for key, asset in read_dir(out, split).items():
            low, high = asset.vertices.min(0), asset.vertices.max(0)
            np.testing.assert_allclose((low + high) / 2, 0, atol=1e-5, err_msg=key)
            assert abs((high - low).max() - 1) < 1e-5, key


def test_the_same_command_gives_the_same_shards_and_a_sample_does_not_depend_on_the_others(dataset, tmp_path):
    for name in ("first", "again"):
        assert main(["pose", str(dataset), "--out", str(tmp_path / name), "--seed", "1"]) == 0
    assert tar_contents(tmp_path / "first") == tar_contents(tmp_path / "again")
    alone = pose_asset(chain_asset(6), seed=1, max_angle=45.0)  # the first test asset, posed alone
    assert encode_sample(alone) == encode_sample(read_dir(tmp_path / "first", "test")[alone.key])
    other_seed = pose_asset(chain_asset(6), seed=2, max_angle=45.0)
    assert np.abs(other_seed.vertices - alone.vertices).max() > 1e-3


def test_broken_samples_and_shards_are_named_skipped_and_counted(dataset, tmp_path, capsys):
    half = chain_asset(50)
    half.key, half.rig.weights = "half_weights", half.rig.weights / 2
    good = chain_asset(51)
    good.key = "tube_good"
    shard = dataset / "test-000001.tar"  # listed in the index
    write_shard(shard, [broken_sample("broken_mesh"), encode_sample(half), encode_sample(good)])
    (dataset / "val-000000.tar").unlink()
    out = tmp_path / "posed"
    assert main(["pose", str(dataset), "--out", str(out)]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err[0] == f"skipped: {dataset / 'val-000000.tar'}: unreadable shard (No such file or directory)"
    assert err[1].startswith(f"skipped: {shard}: sample broken_mesh: field mesh.npz is not a readable .npz")
    assert err[2] == f"skipped: {shard}: sample half_weights: skin weights of vertex 0 sum to 0.5000, not 1"
    assert err[3:] == ["skipped 3 broken (named above)"]
    posed = read_dir(out, "test")
    assert "tube_good" in posed and not {"broken_mesh", "half_weights"} & set(posed)
    assert len(posed) == 4 and read_dir(out, "train") and not read_dir(out, "val")


def test_a_missing_or_empty_input_is_one_line_and_exit_code_2(tmp_path, capsys):
    assert main(["pose", str(tmp_path / "nowhere"), "--out", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err == f"{tmp_path / 'nowhere'}: no such dataset folder\n"
    write_dataset(tmp_path / "empty", train=0, val=0, test=0)
    assert main(["pose", str(tmp_path / "empty"), "--out", str(tmp_path / "out")]) == 2
    assert capsys.readouterr().err == f"{tmp_path / 'empty' / 'index.json'} lists no samples\n"
    assert not (tmp_path / "out").exists()


class Terminal(io.StringIO):
    """A stderr that says it is a terminal, where tqdm draws its bar."""

    def isatty(self) -> bool:
        return True


def test_a_terminal_gets_a_progress_bar_over_the_samples(dataset, tmp_path, monkeypatch):
    monkeypatch.setattr(sys, "stderr", Terminal())
    run_pose(dataset, tmp_path / "posed")
    text = sys.stderr.getvalue()
    assert "pose: 100%" in text and "| 10/10 [" in text


def test_the_evaluation_stream_reads_the_posed_folder(dataset, tmp_path):
    out = tmp_path / "posed"
    run_pose(dataset, out)
    posed = read_dir(out, "test")
    stream = EvalStream("test", resolve_datasets(str(out), "test"), ExampleConfig(16, 8), 2, 0)
    batches = list(stream)
    assert sorted(key for batch in batches for key in batch["__key__"]) == sorted(posed)
    for batch in batches:
        for row, key in enumerate(batch["__key__"]):
            joints = posed[key].rig.joints[bfs_order(posed[key].rig.parents)]
            np.testing.assert_array_equal(batch["joints"][row, : len(joints)].numpy(), joints)
