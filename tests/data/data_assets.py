"""Small rigged assets (closed tubes with a few joints) and shard datasets built from them.

A uniquely named module (not conftest) so that test files can import it unambiguously."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import torch
import webdataset as wds

from rig_lightning.io.shards import Asset, DatasetWriter, encode_sample
from rig_lightning.rig import Frame, Rig

TRAIN_SHARDS, VAL_SHARDS, SHARD_SIZE = 8, 4, 3
NUM_TRAIN, NUM_VAL, NUM_TEST = TRAIN_SHARDS * SHARD_SIZE, 10, 4


def tube_mesh(rings: int = 9, around: int = 8, radius: float = 0.1, bend: float = 0.0):
    """A closed tube along x from -0.5 to 0.5 (bent by `bend` x^2 in y), with end caps."""
    xs = np.linspace(-0.5, 0.5, rings)
    angles = 2 * np.pi * np.arange(around) / around
    ring = np.stack([np.zeros(around), radius * np.cos(angles), radius * np.sin(angles)], 1)
    vertices = [ring + [x, bend * x * x, 0] for x in xs]
    vertices = np.concatenate(vertices + [[[-0.5, bend * 0.25, 0]], [[0.5, bend * 0.25, 0]]])
    faces = []
    for i in range(rings - 1):
        for k in range(around):
            a, b = i * around + k, i * around + (k + 1) % around
            c, d = a + around, b + around
            faces += [(a, b, d), (a, d, c)]
    start, end = rings * around, rings * around + 1
    last = (rings - 1) * around
    for k in range(around):
        faces += [(start, (k + 1) % around, k), (end, last + k, last + (k + 1) % around)]
    return vertices.astype(np.float32), np.asarray(faces, np.int32)


def chain_skeleton(num_joints: int, bend: float = 0.0):
    """A chain of joints along the tube's axis (root at one end)."""
    xs = np.linspace(-0.4, 0.4, num_joints)
    joints = np.stack([xs, bend * xs * xs, np.zeros_like(xs)], 1)
    return joints, np.arange(num_joints) - 1


def star_skeleton():
    """A root in the middle with three children (6 BFS sibling orders)."""
    joints = np.array([[0, 0, 0], [-0.35, 0, 0], [0.35, 0, 0], [0.0, 0.08, 0.0]])
    return joints, np.array([-1, 0, 0, 0])


def tree_skeleton():
    """Root, two children with two children each, one grandchild with a child (8 joints)."""
    joints = np.array(
        [
            [0, 0, 0],
            [-0.2, 0, 0],
            [0.2, 0, 0],
            [-0.4, 0.05, 0],
            [-0.3, -0.05, 0],
            [0.4, 0.05, 0],
            [0.3, -0.05, 0],
            [0.45, 0.05, 0.02],
        ]
    )
    return joints, np.array([-1, 0, 0, 1, 1, 2, 2, 5])


def distance_weights(vertices: np.ndarray, joints: np.ndarray, sigma: float = 0.15) -> np.ndarray:
    """Skin weights falling off with the distance to each joint; rows sum to 1."""
    d2 = ((vertices[:, None] - joints[None]) ** 2).sum(-1)
    weights = np.exp(-(d2 - d2.min(1, keepdims=True)) / sigma**2)
    return (weights / weights.sum(1, keepdims=True)).astype(np.float32)


def make_asset(key: str, joints: np.ndarray, parents: np.ndarray, bend: float = 0.0) -> Asset:
    """A tube with the given skeleton, normalised to the metric frame."""
    vertices, faces = tube_mesh(bend=bend)
    frame = Frame.of(vertices)
    vertices, joints = frame.to_unit(vertices), frame.to_unit(joints)
    rig = Rig(joints, parents, weights=distance_weights(vertices, joints))
    return Asset(
        key,
        vertices,
        faces,
        rig,
        category="tube",
        source="test",
        feature_size=np.full(len(parents), 0.1 * frame.scale, np.float32),
    )


def chain_asset(index: int) -> Asset:
    """The index-th asset of the test datasets: a bent tube with 2 to 6 joints."""
    bend = 0.2 * (index % 5) / 4
    return make_asset(f"tube_{index:03d}", *chain_skeleton(2 + index % 5, bend), bend=bend)


def write_dataset(
    directory, prefix: str = "", train: int = NUM_TRAIN, val: int = NUM_VAL, test: int = NUM_TEST
):
    """A dataset directory with index.json; returns {split: [keys]}."""
    keys = {"train": [], "val": [], "test": []}
    with DatasetWriter(directory, shard_size=SHARD_SIZE) as writer:
        index = 0
        for split, count in (("train", train), ("val", val), ("test", test)):
            for _ in range(count):
                asset = chain_asset(index)
                asset.key = f"{prefix}{asset.key}"
                writer.write(asset, split)
                keys[split].append(asset.key)
                index += 1
    return keys


def shard_of_keys(directory, split: str) -> dict[str, str]:
    """key -> shard file name, read back from the tar files."""
    owner = {}
    for path in sorted(directory.glob(f"{split}-*.tar")):
        for sample in wds.WebDataset(str(path), shardshuffle=False, empty_check=False):
            owner[sample["__key__"]] = path.name
    return owner


def write_shard(path, samples: list[dict]) -> None:
    """A tar shard of ready WebDataset samples (e.g. deliberately broken ones)."""
    with wds.TarWriter(str(path)) as writer:
        for sample in samples:
            writer.write(sample)


def broken_sample(key: str) -> dict:
    """A sample whose mesh field is not an .npz."""
    sample = encode_sample(chain_asset(0))
    sample["__key__"] = key
    sample["mesh.npz"] = b"this is not a zip archive"
    return sample


def fake_trainer(rank: int = 0, world_size: int = 1, epoch: int = 0):
    """What RigDataModule reads from its trainer, for simulating ranks in one process."""
    return SimpleNamespace(global_rank=rank, world_size=world_size, current_epoch=epoch)


BATCH_FIELDS = ("points", "normals", "joints", "parents", "skin", "feature_size", "joint_mask")


def assert_same_batches(first: list[dict], again: list[dict]) -> None:
    """Two non-empty lists of batches with the same keys and tensors, batch by batch."""
    assert len(first) == len(again) > 0
    for a, b in zip(first, again):
        assert a["__key__"] == b["__key__"]
        for name in BATCH_FIELDS:
            assert torch.equal(a[name], b[name]), name
