"""A training worker's memory of decoded assets, so that each is decoded once per run.

Training reads every asset many times (1,800 synthetic assets make 50,000 samples in 30
minutes). Decoding a sample's compressed arrays and measuring its faces are most of the cost of
making an example (docs/data_pipeline.md, Throughput), and both give the same result every
time; only the surface draws, the sibling order and the pose change. `AssetCache` keeps the decoded `Asset` and its
`Surface` by (shard URL, key), up to a budget of bytes. The stream still reads every sample's
bytes from its shard, so the order of samples, and every example, are those of a run without it.
"""

from __future__ import annotations

import logging

import numpy as np

from rig_lightning.data.sampling import Surface
from rig_lightning.io.shards import Asset, decode_sample

log = logging.getLogger(__name__)


def asset_bytes(asset: Asset, surface: Surface) -> int:
    """Memory an asset and its surface hold: the mesh, the dense skin and the face tables."""
    size = sum(array.nbytes for array in (asset.vertices, asset.faces, asset.rig.weights, asset.rig.joints))
    if not np.shares_memory(surface.faces, asset.faces):  # faces converted to integers: a copy
        size += surface.faces.nbytes
    return size + surface.nbytes


class AssetCache:
    """Decoded assets and their surfaces by (shard URL, key), up to `max_bytes` (0: none kept).

    Once the budget is reached it keeps what it holds and decodes the rest every time (logged
    once): training draws shards uniformly, so which assets stay does not bias anything, and no
    eviction means no work per hit. `hits` and `misses` count the lookups.
    """

    def __init__(self, split: str, max_bytes: int):
        if max_bytes < 0:
            raise ValueError(f"the asset cache's budget must be >= 0 bytes, got {max_bytes}")
        self.split = split
        self.max_bytes = max_bytes
        self.entries: dict[tuple[str, str], tuple[Asset, Surface]] = {}
        self.bytes = 0
        self.hits = 0
        self.misses = 0
        self.full = max_bytes == 0

    def get(self, sample: dict) -> tuple[Asset, Surface]:
        """The asset of a raw shard sample and its surface; SampleError / ValueError when broken
        (a broken sample is not kept, so it is reported again each time it is read)."""
        name = (sample.get("__url__", "?"), sample.get("__key__", "?"))
        entry = self.entries.get(name)
        if entry is not None:
            self.hits += 1
            return entry
        self.misses += 1
        asset = decode_sample(sample)
        entry = asset, Surface.of(asset.vertices, asset.faces)
        if not self.full:
            size = asset_bytes(*entry)
            if self.bytes + size <= self.max_bytes:
                self.entries[name], self.bytes = entry, self.bytes + size
            else:
                self.full = True
                log.info(
                    "%s data: the asset cache is full at %d assets (%.0f MB of %.0f); the others are "
                    "decoded each time they are read",
                    self.split,
                    len(self.entries),
                    self.bytes / 2**20,
                    self.max_bytes / 2**20,
                )
        return entry
