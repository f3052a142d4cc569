"""`rig-data pose`: a posed copy of a dataset folder, to score models on posed shapes.

Every sample is posed by the paper's pose augmentation (RigAnything, DOI 10.1145/3731149): one
random rotation per joint, applied down the tree, here to the mesh vertices by linear blend
skinning with the sample's GT weights; each joint moves with its own transform, so bone lengths
are kept. The posed asset goes back to the metric frame (bounding box centred, longest side 1),
and its feature sizes are scaled by the same factor, as the training pipeline scales them.
Faces, skin weights, joint order and names are unchanged; meta.json keeps every field, with
`original_center`/`original_scale` mapping to the posed asset in its own units, and records the
pose under `POSE_FIELD` (`pose` already holds a synthetic creature's rest pose).

The rotations of a sample come from a generator seeded by (seed, key), so a sample's pose does
not depend on the run or on the other samples.
"""

from __future__ import annotations

import json
import sys
import tarfile
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import webdataset as wds
from tqdm import tqdm

from data_tools.stats import _reason
from rig_lightning.data.examples import key_generator
from rig_lightning.io.shards import SPLITS, Asset, DatasetWriter, SampleError, decode_sample
from rig_lightning.rig import (
    Frame,
    Rig,
    RigError,
    bfs_order,
    forward_kinematics,
    linear_blend_skinning,
    posed_joints,
    random_rotations,
)

POSE_FIELD = "pose_augmentation"  # the meta.json record of the copy: {"seed", "max_angle"}


class PoseError(ValueError):
    """An input the command refuses (no dataset folder, no samples, a negative angle); the
    message names it."""


def pose_asset(asset: Asset, seed: int, max_angle: float) -> Asset:
    """The asset in a random pose, back in the metric frame; RigError for a broken rig or mesh.

    Rotation i (identity for i = 0, the root) turns the i-th joint in BFS order (siblings in
    index order), drawn from `key_generator(seed, asset.key)`.
    """
    rig = asset.rig.validate(num_vertices=len(asset.vertices))
    if not np.isfinite(asset.vertices).all():
        raise RigError(f"vertex {np.flatnonzero(~np.isfinite(asset.vertices).all(1))[0]} is not finite")
    order = bfs_order(rig.parents)  # order[bfs] = stored: forward kinematics needs parents first
    bfs_rig = rig.reordered(order)
    rotations = random_rotations(rig.num_joints, max_angle, key_generator(seed, asset.key))  # (K, 3, 3)
    transforms = forward_kinematics(bfs_rig.joints, bfs_rig.parents, rotations)  # (K, 4, 4)
    vertices = linear_blend_skinning(asset.vertices, bfs_rig.weights, transforms)  # (V, 3)
    joints = np.empty((rig.num_joints, 3))  # (K, 3), stored order
    joints[order] = posed_joints(bfs_rig.joints, transforms)
    frame = Frame.of(vertices)
    extra = {**asset.extra, POSE_FIELD: {"seed": seed, "max_angle": max_angle}}
    if "original_center" in extra and "original_scale" in extra:
        # own = stored / s0 + c0 and stored = unit / s + c, so unit = (own - (c0 + c / s0)) * s0 s
        old_scale = float(extra["original_scale"])
        center = np.asarray(extra["original_center"], np.float64) + frame.center / old_scale
        extra.update(original_center=[float(x) for x in center], original_scale=old_scale * frame.scale)
    feature_size = asset.feature_size
    return Asset(
        key=asset.key,
        vertices=frame.to_unit(vertices),
        faces=asset.faces,
        rig=Rig(frame.to_unit(joints), rig.parents, rig.names, rig.weights),
        category=asset.category,
        source=asset.source,
        license=asset.license,
        feature_size=None if feature_size is None else (feature_size * frame.scale).astype(np.float32),
        extra=extra,
    )


def listed_shards(directory: Path) -> tuple[dict[str, list[Path]], int]:
    """The shards of every split that `directory/index.json` lists, and its sample count."""
    index_path = directory / "index.json"
    if not index_path.is_file():
        raise PoseError(f"{directory}: no index.json, not a dataset folder")
    try:
        splits = json.loads(index_path.read_text())["splits"]
        shards = {
            split: [directory / name for name in splits.get(split, {}).get("shards", [])] for split in SPLITS
        }
        total = sum(int(splits.get(split, {}).get("num_samples", 0)) for split in SPLITS)
    except (ValueError, KeyError, TypeError, AttributeError) as error:  # not JSON, or not an index
        raise PoseError(f"{index_path}: not a readable index ({type(error).__name__}: {error})") from None
    if total == 0:
        raise PoseError(f"{index_path} lists no samples")
    return shards, total


def samples_in(shard: Path) -> int:
    """Samples in one tar shard, counted from its member names (headers only, nothing decoded)."""
    try:
        with tarfile.open(shard) as tar:
            return len({name.split(".", 1)[0] for name in tar.getnames()})
    except (OSError, tarfile.TarError):
        return 0  # unreadable: the posing pass reports it


def shard_samples(shard: Path, skip: Callable[[str], None]) -> Iterator[dict]:
    """The raw samples of one shard; an unreadable shard (missing, truncated, not a tar) is passed
    to `skip`, and the samples read before it broke are kept."""
    dataset = wds.WebDataset(str(shard), shardshuffle=False, empty_check=False, handler=wds.reraise_exception)
    try:
        yield from dataset
    except Exception as error:  # tar, gzip and OS errors come in many types
        skip(f"{shard}: unreadable shard ({_reason(error)})")


def run_pose(source: Path, out: Path, seed: int = 0, max_angle: float = 45.0) -> dict:
    """Write the posed copy of dataset folder `source` into `out`: the same splits, shard size
    and keys. A broken sample or shard is skipped and named (on stderr at once, and in
    `skipped`), never repaired. Raises PoseError for an input it refuses."""
    source, out = Path(source), Path(out)
    if max_angle < 0:
        raise PoseError(f"--max-angle {max_angle} must be >= 0 (degrees)")
    if not source.is_dir():
        raise PoseError(f"{source}: no such dataset folder")
    if out.resolve() == source.resolve():
        raise PoseError(f"{out}: the copy must go to another folder than its input")
    shards, total = listed_shards(source)
    # the largest input shard: a DatasetWriter of that size lays the samples out as the input
    shard_size = max((samples_in(shard) for names in shards.values() for shard in names), default=0) or 1
    problems: list[str] = []

    def skip(problem: str) -> None:
        problems.append(problem)
        tqdm.write(f"skipped: {problem}", file=sys.stderr)  # above the bar

    # on stderr, and only on a terminal (disable=None): logs and pipes get the skip lines alone
    progress = tqdm(total=total, desc="pose", unit="sample", file=sys.stderr, disable=None)
    with DatasetWriter(out, shard_size=shard_size) as writer:
        for split, names in shards.items():
            for shard in names:
                for sample in shard_samples(shard, skip):
                    progress.update()
                    try:
                        asset = decode_sample(sample)
                    except SampleError as error:  # its message names the key
                        skip(f"{shard}: {error}")
                        continue
                    try:
                        writer.write(pose_asset(asset, seed, max_angle), split)
                    except RigError as error:
                        skip(f"{shard}: sample {asset.key}: {error}")
    progress.close()
    return {
        "num_listed": total,
        "num_posed": sum(writer.counts.values()),
        "splits": dict(writer.counts),
        "shard_size": shard_size,
        "skipped": problems,
    }
