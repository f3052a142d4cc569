"""The report's test sets by category: one shard per category, and the pooled "all" row.

`split_by_category` copies every sample of a set of shards, unchanged, into one shard per category
(read from its meta.json), so that `rig-lightning evaluate` and the baselines score each category
on its own; an example is drawn from a generator seeded by (seed, asset key), so a shape gets the
same points in its category's shard as in the whole set. A sample that cannot be decoded is not
copied: its reason is kept in the summary, which the report prints.

`pooled` averages per-category metrics into the whole set's, weighting each category by the
shapes each metric is averaged over (docs/metrics.md): the valid shapes (those with a generated
joint) for the skeleton metrics, every shape for the joint counts and connectivity, the shapes
with GT skin weights for the skinning metrics. That is the mean over all shapes that one
evaluation of the whole set gives.
"""

from __future__ import annotations

import io
import json
import math
import tarfile
from collections import Counter
from contextlib import ExitStack
from pathlib import Path

import numpy as np
from webdataset.tariterators import tarfile_samples

from rig_lightning.io.shards import SampleError, decode_sample

SKELETON_KEYS = ("iou", "precision", "recall", "cd_j2j", "cd_j2b", "cd_b2b", "edit_distance")
SKIN_TOLERANCE = 0.01  # a vertex's GT weights are scored when they sum to 1 within this (docs/metrics.md)


def split_by_category(urls: list[str], folder: Path, limit: int | None = None) -> dict:
    """Write the samples of the shards `urls` to `folder/<category>.tar` (the first `limit` of each
    category when given). Returns {"categories": {category: {"shards", "shapes", "skin_shapes",
    "packages"}}, "unreadable": ["url: reason", ...]}."""
    folder.mkdir(parents=True, exist_ok=True)
    with ExitStack() as open_shards:
        return _split(urls, folder, limit, open_shards)


def _split(urls: list[str], folder: Path, limit: int | None, open_shards: ExitStack) -> dict:
    writers: dict[str, tarfile.TarFile] = {}
    categories: dict[str, dict] = {}
    unreadable: list[str] = []
    for sample in tarfile_samples(({"url": url} for url in urls), handler=_keep_going(unreadable)):
        try:
            asset = decode_sample(sample)
        except SampleError as error:
            unreadable.append(f"{sample.get('__url__', '?')}: {error}")
            continue
        entry = categories.setdefault(
            asset.category,
            {
                "shards": str(folder / f"{asset.category}.tar"),
                "shapes": 0,
                "skin_shapes": 0,
                "packages": Counter(),
            },
        )
        if limit is not None and entry["shapes"] >= limit:
            continue
        if asset.category not in writers:
            writers[asset.category] = open_shards.enter_context(tarfile.open(entry["shards"], "w"))
        for field, value in sample.items():
            if not field.startswith("__"):
                info = tarfile.TarInfo(f"{sample['__key__']}.{field}")
                info.size = len(value)
                writers[asset.category].addfile(info, io.BytesIO(value))
        entry["shapes"] += 1
        entry["skin_shapes"] += int(bool((np.abs(asset.rig.weights.sum(1) - 1) <= SKIN_TOLERANCE).any()))
        meta = json.loads(sample["meta.json"])
        entry["packages"][meta.get("package", "synthetic")] += 1
    for entry in categories.values():
        entry["packages"] = dict(entry["packages"])
    return {"categories": dict(sorted(categories.items())), "unreadable": unreadable}


def _keep_going(errors: list[str]):
    """A WebDataset handler that records a shard's read error and goes on with the next."""

    def handler(error: Exception) -> bool:
        errors.append(str(error))
        return True

    return handler


def metric_weight(key: str, row: dict, skin_shapes: int) -> float:
    """The shapes `row`'s value of `key` is averaged over (see the module docstring)."""
    shapes = row.get("num_shapes") or 0
    if key in SKELETON_KEYS:
        return shapes - (row.get("num_invalid") or 0)
    if key.startswith("skin_"):
        return skin_shapes
    return shapes


def pooled(rows: list[dict], skin_shapes: list[int]) -> dict:
    """The whole set's metrics from per-category `rows` (one method's metric dicts) and each
    category's count of shapes with GT skin weights. Keys missing or null in a row count with
    weight 0 there; a key no row has is null; counts (`num_*`) are summed."""
    keys = [
        k for k in dict.fromkeys(k for row in rows for k in row) if isinstance(_first(rows, k), (int, float))
    ]
    out: dict = {}
    for key in keys:
        if key.startswith("num_"):
            out[key] = float(sum(row.get(key) or 0 for row in rows))
            continue
        pairs = [
            (row[key], metric_weight(key, row, skin))
            for row, skin in zip(rows, skin_shapes)
            if row.get(key) is not None and not (isinstance(row[key], float) and math.isnan(row[key]))
        ]
        total = sum(w for _, w in pairs)
        out[key] = math.fsum(v * w for v, w in pairs) / total if total else None
    return out


def _first(rows: list[dict], key: str):
    return next((row[key] for row in rows if row.get(key) is not None), None)
