"""Procedural rigged assets: one `Asset` per (seed, index), and shards of many.

An asset is built in four steps: a category builder draws a skeleton with the solid parts its
joints move (a `Body`); the union of the parts is meshed by marching cubes; skin weights follow
from the bones (see `skinning`); the result is moved to the metric frame and its per-joint
feature size is measured. A draw whose mesh fails a check (a joint outside, a broken surface,
too few or many vertices) is redrawn from the next attempt's random stream, so every index
still gives one deterministic asset.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from functools import partial
from multiprocessing import get_context
from pathlib import Path

import numpy as np
from tqdm import tqdm

from rig_lightning.io.shards import Asset, DatasetWriter
from rig_lightning.metrics.functional import feature_size
from rig_lightning.rig import MAX_JOINTS, Frame, Rig

from .animals import quadruped
from .avian import avian
from .bodies import Body
from .crawlers import insectoid, serpent
from .humanoid import humanoid
from .layers import Layers, Shell
from .marine import marine
from .meshing import Solid, defects, mesh_parts
from .objects import articulated
from .sdf import Union
from .skinning import skin_weights

BUILDERS = {
    "humanoid": humanoid,
    "quadruped": quadruped,
    "avian": avian,
    "marine": marine,
    "insectoid": insectoid,
    "serpent": serpent,
    "articulated": articulated,
}
CATEGORIES = tuple(BUILDERS)
MAX_ATTEMPTS = 8
TARGET_VERTICES = (3000, 8000)
# Clothing doubles the surface it covers (inside and out); up to this many times the vertices
# keep the body under it as finely meshed, within the accepted range.
LAYERED_VERTICES, MAX_TARGET = 3.0, 8500


def category_of(index: int) -> str:
    """The category of asset `index` when none is asked for: they take turns, so even a small
    dataset has every category."""
    return CATEGORIES[index % len(CATEGORIES)]


@dataclass
class Draft:
    """An accepted draw: the body as built, its solid as meshed (vertices in the builder's
    frame, in the asset's vertex order, with their layer labels) and the asset."""

    body: Body
    solid: Solid
    asset: Asset


def generate_asset(seed: int, index: int, category: str | None = None) -> Asset:
    """The asset number `index` of the dataset drawn with `seed` (both non-negative), in the
    metric frame, with key `synth_{seed}_{index:06d}`; the same arguments give the same arrays."""
    return generate_draft(seed, index, category).asset


def generate_draft(seed: int, index: int, category: str | None = None) -> Draft:
    """`generate_asset`, with the body and solid it was made from."""
    category = category or category_of(index)
    if category not in BUILDERS:
        raise ValueError(f"unknown category {category!r}; expected one of {', '.join(CATEGORIES)}")
    problems = []
    for attempt in range(MAX_ATTEMPTS):
        rng = np.random.default_rng([seed, index, attempt])
        draft, problems = _attempt(rng, category, key=f"synth_{seed}_{index:06d}")
        if draft is not None:
            return draft
    raise RuntimeError(f"no valid {category} for seed {seed}, index {index}: {'; '.join(problems)}")


def _attempt(rng: np.random.Generator, category: str, key: str) -> tuple[Draft | None, list[str]]:
    body: Body = BUILDERS[category](rng)
    joints = np.asarray(body.positions)
    layers = Layers(Union(body.parts, body.blend), body.items)
    extra_surface = min(layers.area() / Layers(layers.body, []).area(), LAYERED_VERTICES)
    solid = mesh_parts(layers, min(int(rng.integers(*TARGET_VERTICES) * extra_surface), MAX_TARGET))
    problems = defects(solid, joints)
    if problems:
        return None, problems
    weights = skin_weights(solid, body)
    # A quarter turn about the vertical is exact, so facing varies at no cost to the mesh.
    turn = _quarter_turn(int(rng.integers(4)))
    vertices, joints = solid.vertices @ turn.T, joints @ turn.T
    frame = Frame.of(vertices)
    vertices, joints = frame.to_unit(vertices), frame.to_unit(joints)
    faces = solid.faces.astype(np.int32)
    rig = Rig(joints, np.asarray(body.parents), list(body.names), weights)
    rig.validate(num_vertices=len(vertices), max_joints=MAX_JOINTS)
    asset = Asset(
        key=key,
        vertices=vertices,
        faces=faces,
        rig=rig,
        category=category,
        source="synthetic",
        license="CC0",
        feature_size=feature_size(vertices, faces, joints, rig.parents).astype(np.float32),
        extra={
            "original_center": frame.center.tolist(),
            "original_scale": float(frame.scale),
            "variant": body.variant,
            **description(body),
        },
    )
    return Draft(body, solid, asset), []


def description(body: Body) -> dict:
    """What a study may split results by: the rest pose, the clothing ("none", "robe",
    "shirt_trousers", ...), the rigid accessories and the optional features of the body."""
    cloth = [item.kind for item in body.items if isinstance(item, Shell) and item.owner is None]
    return {
        "pose": body.pose,
        "clothing": "_".join(cloth) or "none",
        "accessories": [item.kind for item in body.items if item.owner is not None],
        "features": body.features(),
    }


def _quarter_turn(turns: int) -> np.ndarray:
    """Rotation about +y by `turns` quarter turns, with exact integer entries."""
    c, s = [(1, 0), (0, 1), (-1, 0), (0, -1)][turns]
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], dtype=float)


def run_synth(out: Path, num: int, seed: int, shard_size: int = 256, workers: int = 2) -> dict:
    """Write `num` assets of `seed` as train/val/test shards under `out`; returns the index.

    Assets are generated by a pool of `workers` processes and written in index order, so the
    shards are the same for any number of workers.
    """
    writer = DatasetWriter(out, shard_size=shard_size)
    make = partial(generate_asset, seed)
    pool = None
    try:
        if workers > 1:
            # spawn: the workers must not inherit thread pools (BLAS, torch) from the parent.
            # An executor rather than multiprocessing.Pool: when a worker dies (killed, out of
            # memory) the run fails with BrokenProcessPool instead of waiting forever.
            pool = ProcessPoolExecutor(workers, mp_context=get_context("spawn"))
            _write_all(writer, pool.map(make, range(num), chunksize=4), num)
        else:
            _write_all(writer, map(make, range(num)), num)
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
        index = writer.close()
    return index


def _write_all(writer: DatasetWriter, assets, num: int) -> None:
    for asset in tqdm(assets, total=num, desc="synth", unit="asset"):
        writer.write(asset)
