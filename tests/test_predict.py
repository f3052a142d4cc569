"""`rig-lightning predict`: per test asset a skinned GLB of its mesh and a RigNet txt of the same rig,
and predictions.json with each asset's joint count or error (`callbacks.RigWriter`)."""

from __future__ import annotations

import json
import tarfile
from types import SimpleNamespace

import lightning as L
import numpy as np
import pytest
import torch

from rig_lightning.callbacks import RigWriter
from rig_lightning.cli import cli_main
from rig_lightning.io.gltf import read_gltf
from rig_lightning.io.rignet import read_rig_info
from rig_lightning.io.shards import decode_sample

pytestmark = pytest.mark.usefixtures("single_thread")


def shard_assets(shards) -> dict:
    """{key: asset} of the test split, read from the shard files with the standard library."""
    samples: dict[str, dict] = {}
    for shard in sorted(shards.glob("test-*.tar")):
        with tarfile.open(shard) as tar:
            for member in tar.getmembers():
                key, field = member.name.split(".", 1)
                samples.setdefault(key, {"__key__": key})[field] = tar.extractfile(member).read()
    return {key: decode_sample(sample) for key, sample in samples.items()}


def test_predict_writes_a_rigged_glb_and_a_rignet_txt_per_test_asset(
    tmp_path, tiny_fit_args, synthetic_shards
):
    run = tmp_path / "run"
    module = cli_main(tiny_fit_args(run, 1), run=False).model  # the network the config builds
    checkpoint = tmp_path / "tiny.ckpt"
    torch.save({"state_dict": module.state_dict(), "pytorch-lightning_version": L.__version__}, checkpoint)

    cli = cli_main(["predict", *tiny_fit_args(run, 1), "--ckpt_path", str(checkpoint)])
    assert cli.trainer.predict_loop.predictions == []  # written by the writer, not kept

    folder = run / "predictions"
    summary = json.loads((folder / "predictions.json").read_text())
    assets = shard_assets(synthetic_shards)
    assert sorted(entry["key"] for entry in summary["assets"]) == sorted(assets) and len(assets) >= 2
    assert summary["written"] == len(assets) and summary["failed"] == 0
    for entry in summary["assets"]:
        asset = assets[entry["key"]]
        rigged = read_gltf(folder / f"{entry['key']}.glb")
        np.testing.assert_array_equal(rigged.vertices, asset.vertices)  # the asset's own mesh
        np.testing.assert_array_equal(rigged.faces, asset.faces)
        txt = read_rig_info(folder / f"{entry['key']}_rig.txt", len(asset.vertices))
        assert txt.num_joints == entry["joints"] >= 1
        np.testing.assert_allclose(rigged.rig.weights.sum(1), 1.0, atol=1e-5)
        assert ((rigged.rig.weights > 0).sum(1) <= 4).all()
        # the GLB reader leaves out (and notes) joints that weigh no vertex; the ones it keeps are the txt's
        in_txt = dict(zip(txt.names, txt.joints))
        np.testing.assert_allclose(rigged.rig.joints, [in_txt[name] for name in rigged.rig.names], atol=1e-5)


def test_a_failing_asset_is_recorded_and_the_others_written(tmp_path, capsys):
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], np.float32)
    faces = np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]])
    good = {
        "key": "good",
        "joints": np.zeros((2, 3), np.float32),
        "parents": np.array([-1, 0]),
        "vertices": vertices,
        "faces": faces,
        "vertex_normals": np.zeros((4, 3), np.float32),
        "weights": np.full((4, 2), 0.5, np.float32),
    }
    cycle = {**good, "key": "cycle", "parents": np.array([1, 0])}  # no root: not a tree
    writer = RigWriter(output_dir=str(tmp_path))
    trainer = SimpleNamespace(world_size=1, global_rank=0, default_root_dir=str(tmp_path / "unused"))
    writer.on_predict_epoch_start(trainer, None)
    writer.write_on_batch_end(trainer, None, [cycle, good], None, None, 0, 0)
    writer.on_predict_epoch_end(trainer, None)
    summary = json.loads((tmp_path / "predictions.json").read_text())
    assert summary["written"] == 1 and summary["failed"] == 1
    failed, written = summary["assets"]
    assert failed == {
        "key": "cycle",
        "joints": 2,
        "error": "cycle: the skeleton must have exactly one root, found 0",
    }
    assert written["outputs"]["glb"] == str(tmp_path / "good.glb") and (tmp_path / "good_rig.txt").is_file()
    assert (
        capsys.readouterr().err
        == "rig-lightning predict: cycle: the skeleton must have exactly one root, found 0\n"
    )


def test_keys_that_share_a_file_name_get_their_own_files(tmp_path):
    writer = RigWriter(output_dir=str(tmp_path))
    writer.on_predict_epoch_start(SimpleNamespace(default_root_dir=str(tmp_path)), None)
    # '/' becomes '_': "a/b" and "a_b" would both be a_b.glb, and a later batch must not reuse a name
    assert [writer.file_name(key) for key in ("a/b", "a_b", "a/b")] == ["a_b", "a_b-2", "a_b-3"]
    assert writer.file_name("c") == "c"
