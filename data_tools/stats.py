"""`rig-data stats`: what a set of shards holds, as the paper's data table and figure."""

from __future__ import annotations

import json
import sys
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
from tqdm import tqdm
from webdataset.shardlists import expand_urls

from rig_lightning.io.shards import SampleError, decode_sample


def shard_urls(shards: str) -> list[str]:
    """The shards behind SHARDS: every `*.tar` of a dataset directory, else the WebDataset URL
    expanded (`::`, braces), one URL per shard."""
    if Path(shards).is_dir():
        return [str(path) for path in sorted(Path(shards).glob("*.tar"))]
    return expand_urls(shards)


def _reason(error: Exception) -> str:
    """A one-line reason for a shard that cannot be read (tar errors carry the stream too)."""
    if isinstance(error, OSError) and error.strerror:
        return error.strerror
    return f"{type(error).__name__}: {error.args[0] if error.args else error}"


def _summary(values: list[int]) -> dict | None:
    if not values:
        return None
    return {
        "min": int(np.min(values)),
        "max": int(np.max(values)),
        "mean": float(np.mean(values)),
        "median": float(np.median(values)),
    }


def collect_stats(shards: str) -> dict:
    """Counts per category, joint-count and mesh-size summaries of the samples in `shards`.

    A broken sample or an unreadable shard (missing, truncated, not a tar) is named in
    `broken` and skipped; samples read from a shard before it broke still count.
    """
    import webdataset as wds

    categories: Counter = Counter()
    joints_by_category: dict[str, list[int]] = defaultdict(list)
    joint_counts: list[int] = []
    vertex_counts: list[int] = []
    face_counts: list[int] = []
    broken: list[str] = []
    urls = shard_urls(shards)
    # one step per shard (its sample count is known only once read); on a terminal only, as in convert
    for url in tqdm(urls, desc="stats", unit="shard", file=sys.stderr, disable=None):
        dataset = wds.WebDataset(url, shardshuffle=False, empty_check=False, handler=wds.reraise_exception)
        try:
            for sample in dataset:
                try:
                    asset = decode_sample(sample)
                except SampleError as error:
                    broken.append(f"{url}: {error}")
                    continue
                categories[asset.category] += 1
                joints_by_category[asset.category].append(asset.rig.num_joints)
                joint_counts.append(asset.rig.num_joints)
                vertex_counts.append(len(asset.vertices))
                face_counts.append(len(asset.faces))
        except Exception as error:  # tar, gzip and OS errors come in many types
            broken.append(f"{url}: unreadable shard ({_reason(error)})")
    return {
        "num_shards": len(urls),
        "num_samples": len(joint_counts),
        "categories": dict(sorted(categories.items())),
        "joints": _summary(joint_counts),
        "joints_by_category": {c: _summary(v) for c, v in sorted(joints_by_category.items())},
        "vertices": _summary(vertex_counts),
        "faces": _summary(face_counts),
        "joint_count_histogram": dict(sorted(Counter(joint_counts).items())),
        "broken": broken,
    }


def plot_stats(stats: dict, out: Path) -> list[Path]:
    """The category bar chart and the joint-count histogram as PNG files in `out`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    fig, ax = plt.subplots(figsize=(6, 3.5))
    names, counts = zip(*stats["categories"].items()) if stats["categories"] else ((), ())
    ax.bar(names, counts, color="tab:blue")
    ax.set_ylabel("assets")
    ax.set_title(f"Categories ({stats['num_samples']} assets)")
    ax.tick_params(axis="x", rotation=30)
    fig.tight_layout()
    paths.append(out / "categories.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 3.5))
    histogram = stats["joint_count_histogram"]
    ax.bar(list(histogram), list(histogram.values()), width=1.0, color="tab:orange")
    ax.set_xlabel("joints per asset")
    ax.set_ylabel("assets")
    ax.set_title("Joint counts")
    fig.tight_layout()
    paths.append(out / "joint_counts.png")
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    return paths


def run_stats(shards: str, out: Path) -> dict:
    """Write `stats.json`, `categories.png` and `joint_counts.png` for `shards` into `out`."""
    out.mkdir(parents=True, exist_ok=True)
    stats = collect_stats(shards)
    (out / "stats.json").write_text(json.dumps(stats, indent=2))
    plot_stats(stats, out)
    return stats
