"""Shard samples: one rigged asset as a WebDataset sample, and the writer of a split dataset.

A sample has the key `__key__` (the asset id, no dots) and three fields (schema in
docs/data_format.md):

- `mesh.npz`: `vertices` float32 [V, 3], `faces` int32 [F, 3], in the metric frame;
- `rig.npz`: `joints` float32 [K, 3], `parents` int32 [K] (-1 root), and the skin as COO triplets
  `skin_vertex` int32 [N], `skin_joint` int16 [N], `skin_weight` float32 [N] (non-zeros only);
- `meta.json`: `schema_version`, `category`, `source`, `license`, `joint_names`,
  `feature_size` (per joint, metric frame), `original_center`, `original_scale`.

The fields are written as raw bytes and read back without pickle.
"""

from __future__ import annotations

import hashlib
import io
import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rig_lightning.rig import Rig

SCHEMA_VERSION = 1
SPLITS = ("train", "val", "test")


class SampleError(ValueError):
    """A shard sample that cannot be decoded; the message names the key."""


@dataclass
class Asset:
    """A rigged mesh with its provenance: what one shard sample holds."""

    key: str
    vertices: np.ndarray  # (V, 3) float32
    faces: np.ndarray  # (F, 3) int32
    rig: Rig  # weights (V, K)
    category: str = "unknown"
    source: str = "unknown"
    license: str = "unknown"
    feature_size: np.ndarray | None = None  # (K,) float32
    extra: dict = field(default_factory=dict)  # more meta.json fields (e.g. original frame)


def _npz_bytes(**arrays: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    return buffer.getvalue()


def _load_npz(data: bytes, key: str, name: str) -> dict[str, np.ndarray]:
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            return {k: npz[k] for k in npz.files}
    except Exception as error:  # zip and format errors come in many types
        raise SampleError(f"sample {key}: field {name} is not a readable .npz ({error})") from None


def encode_sample(asset: Asset) -> dict[str, bytes | str]:
    """The WebDataset sample (key and byte fields) for one asset."""
    if "." in asset.key:
        raise ValueError(f"asset key {asset.key!r} contains a dot, which WebDataset splits on")
    weights = asset.rig.weights
    vertex, joint = np.nonzero(weights)
    meta = {
        "schema_version": SCHEMA_VERSION,
        "category": asset.category,
        "source": asset.source,
        "license": asset.license,
        "joint_names": list(asset.rig.names),
        "feature_size": None if asset.feature_size is None else [float(x) for x in asset.feature_size],
        **asset.extra,
    }
    return {
        "__key__": asset.key,
        "mesh.npz": _npz_bytes(
            vertices=np.asarray(asset.vertices, np.float32), faces=np.asarray(asset.faces, np.int32)
        ),
        "rig.npz": _npz_bytes(
            joints=asset.rig.joints.astype(np.float32),
            parents=asset.rig.parents.astype(np.int32),
            skin_vertex=vertex.astype(np.int32),
            skin_joint=joint.astype(np.int16),
            skin_weight=weights[vertex, joint].astype(np.float32),
        ),
        "meta.json": json.dumps(meta).encode(),
    }


def decode_sample(sample: dict) -> Asset:
    """The asset of a raw WebDataset sample (fields as bytes); SampleError if it is broken."""
    key = sample.get("__key__", "?")
    for name in ("mesh.npz", "rig.npz", "meta.json"):
        if name not in sample:
            raise SampleError(f"sample {key}: field {name} is missing")
    mesh = _load_npz(sample["mesh.npz"], key, "mesh.npz")
    rig = _load_npz(sample["rig.npz"], key, "rig.npz")
    try:
        meta = json.loads(sample["meta.json"])
        vertices, faces = mesh["vertices"], mesh["faces"]
        joints, parents = rig["joints"], rig["parents"]
        weights = np.zeros((len(vertices), len(parents)), np.float32)
        weights[rig["skin_vertex"], rig["skin_joint"]] = rig["skin_weight"]
    except (KeyError, IndexError, ValueError) as error:
        raise SampleError(f"sample {key}: inconsistent fields ({error})") from None
    extra = {k: v for k, v in meta.items() if k not in _META_KEYS}
    feature_size = meta.get("feature_size")
    return Asset(
        key=key,
        vertices=vertices,
        faces=faces,
        rig=Rig(joints, parents, meta.get("joint_names") or [], weights),
        category=meta.get("category", "unknown"),
        source=meta.get("source", "unknown"),
        license=meta.get("license", "unknown"),
        feature_size=None if feature_size is None else np.asarray(feature_size, np.float32),
        extra=extra,
    )


_META_KEYS = {"schema_version", "category", "source", "license", "joint_names", "feature_size"}


def split_of(key: str, fractions: tuple[float, float, float] = (0.9, 0.05, 0.05)) -> str:
    """The split of an asset, a deterministic function of its key alone."""
    position = int(hashlib.sha1(key.encode()).hexdigest()[:8], 16) / 0xFFFFFFFF
    if position < fractions[0]:
        return "train"
    return "val" if position < fractions[0] + fractions[1] else "test"


class DatasetWriter:
    """Writes assets into `DIR/{split}-{shard:06d}.tar` shards and `DIR/index.json`.

    The index lists, per split, the shard files this writer wrote and the sample count, so
    loaders know how many samples a validation pass has. Shards of an earlier, larger run left
    in the folder are not listed (loaders read the index), and `close` warns about them. Use as
    a context manager.
    """

    def __init__(self, out_dir: str | Path, shard_size: int = 256, fractions=(0.9, 0.05, 0.05)):
        import webdataset as wds

        self._wds = wds
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.shard_size = shard_size
        self.fractions = fractions
        self._writers: dict = {}
        self.counts = {split: 0 for split in SPLITS}
        self.written: dict[str, list[str]] = {split: [] for split in SPLITS}  # shard names, in order

    def write(self, asset: Asset, split: str | None = None) -> str:
        """Write one asset; its split follows from its key unless given. Returns the split."""
        split = split or split_of(asset.key, self.fractions)
        if split not in self._writers:
            pattern = str(self.out_dir / f"{split}-%06d.tar")
            self._writers[split] = self._wds.ShardWriter(pattern, maxcount=self.shard_size, verbose=0)
        writer = self._writers[split]
        writer.write(encode_sample(asset))
        name = Path(writer.fname).name  # the shard this sample went to
        if not self.written[split] or self.written[split][-1] != name:
            self.written[split].append(name)
        self.counts[split] += 1
        return split

    def close(self) -> dict:
        for writer in self._writers.values():
            writer.close()
        index = {
            "schema_version": SCHEMA_VERSION,
            "splits": {
                split: {"num_samples": self.counts[split], "shards": self.written[split]} for split in SPLITS
            },
        }
        listed = {name for names in self.written.values() for name in names}
        stale = sorted(
            p.name for split in SPLITS for p in self.out_dir.glob(f"{split}-*.tar") if p.name not in listed
        )
        if stale:
            warnings.warn(
                f"{self.out_dir}: {len(stale)} shard(s) from an earlier run are not in index.json "
                f"and will not be read ({', '.join(stale[:3])}{', ...' if len(stale) > 3 else ''})",
                stacklevel=2,
            )
        (self.out_dir / "index.json").write_text(json.dumps(index, indent=2))
        return index

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
