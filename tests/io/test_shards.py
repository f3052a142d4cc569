"""Tests of the shard sample format and the split dataset writer."""

import json

import numpy as np
import pytest
import webdataset as wds

from rig_lightning.io.shards import Asset, DatasetWriter, SampleError, decode_sample, encode_sample, split_of
from rig_lightning.rig import Rig


def make_asset(key="asset_0", seed=0):
    rng = np.random.default_rng(seed)
    weights = rng.random((30, 4)) * (rng.random((30, 4)) > 0.5)
    weights[:, 0] += 0.01  # no empty rows
    rig = Rig(
        rng.normal(size=(4, 3)),
        [-1, 0, 1, 1],
        ["hip", "spine", "l_arm", "r_arm"],
        weights / weights.sum(1, keepdims=True),
    )
    return Asset(
        key,
        rng.normal(size=(30, 3)),
        rng.integers(0, 30, (40, 3)),
        rig,
        category="humanoid",
        source="test",
        license="CC0",
        feature_size=np.array([0.1, 0.2, 0.05, 0.05]),
        extra={"original_scale": 2.0},
    )


def test_encode_decode_round_trip():
    asset = make_asset()
    back = decode_sample(encode_sample(asset))
    np.testing.assert_array_equal(back.vertices, asset.vertices.astype(np.float32))
    np.testing.assert_array_equal(back.faces, asset.faces)
    np.testing.assert_array_equal(back.rig.joints, asset.rig.joints)
    np.testing.assert_array_equal(back.rig.parents, asset.rig.parents)
    np.testing.assert_array_equal(back.rig.weights, asset.rig.weights)  # sparse layout is exact
    assert back.rig.names == ["hip", "spine", "l_arm", "r_arm"]
    assert (back.category, back.source, back.license) == ("humanoid", "test", "CC0")
    np.testing.assert_allclose(back.feature_size, [0.1, 0.2, 0.05, 0.05])
    assert back.extra == {"original_scale": 2.0}


def test_keys_with_dots_are_refused():
    with pytest.raises(ValueError, match="contains a dot"):
        encode_sample(make_asset(key="model.v2"))


def test_broken_samples_name_their_key():
    sample = encode_sample(make_asset())
    with pytest.raises(SampleError, match="sample asset_0: field rig.npz is missing"):
        decode_sample({k: v for k, v in sample.items() if k != "rig.npz"})
    with pytest.raises(SampleError, match="sample asset_0: field mesh.npz is not a readable"):
        decode_sample({**sample, "mesh.npz": sample["mesh.npz"][:50]})


def test_split_is_a_function_of_the_key():
    keys = [f"a{i}" for i in range(2000)]
    splits = [split_of(k) for k in keys]
    assert splits == [split_of(k) for k in keys]
    fractions = {s: splits.count(s) / len(keys) for s in ("train", "val", "test")}
    assert fractions["train"] == pytest.approx(0.9, abs=0.03)
    assert fractions["val"] == pytest.approx(0.05, abs=0.02)


def test_writer_shards_and_index(tmp_path):
    with DatasetWriter(tmp_path, shard_size=3) as writer:
        for i in range(10):
            writer.write(make_asset(f"a{i}", seed=i), split="train" if i < 7 else "val")
    index = json.loads((tmp_path / "index.json").read_text())
    assert index["splits"]["train"] == {"num_samples": 7, "shards": [f"train-00000{i}.tar" for i in range(3)]}
    assert index["splits"]["val"]["num_samples"] == 3
    assert index["splits"]["test"] == {"num_samples": 0, "shards": []}
    urls = [str(tmp_path / name) for name in index["splits"]["train"]["shards"]]
    keys = [decode_sample(s).key for s in wds.WebDataset(urls, shardshuffle=False)]
    assert keys == [f"a{i}" for i in range(7)]


def test_a_smaller_run_into_a_used_folder_lists_only_its_own_shards_and_warns(tmp_path):
    with DatasetWriter(tmp_path, shard_size=2) as writer:
        for i in range(7):
            writer.write(make_asset(f"old{i}", seed=i), split="train")  # train-000000..000003
    with pytest.warns(UserWarning, match=r"2 shard\(s\) from an earlier run.*train-000002.tar"):
        with DatasetWriter(tmp_path, shard_size=2) as writer:
            for i in range(3):
                writer.write(make_asset(f"new{i}", seed=i), split="train")  # train-000000..000001
    index = json.loads((tmp_path / "index.json").read_text())
    assert index["splits"]["train"] == {"num_samples": 3, "shards": ["train-000000.tar", "train-000001.tar"]}
    urls = [str(tmp_path / name) for name in index["splits"]["train"]["shards"]]
    assert [decode_sample(s).key for s in wds.WebDataset(urls, shardshuffle=False)] == [
        "new0",
        "new1",
        "new2",
    ]
