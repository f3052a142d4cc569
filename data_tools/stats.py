"""`rig-data stats`: what a set of shards holds, as the paper's data table and figure."""
from __future__ import annotations

import json
import logging
from collections import Counter
from pathlib import Path

import numpy as np

from rig_lightning.io.shards import SampleError, decode_sample

log = logging.getLogger(__name__)


def collect_stats(url: str) -> dict:
    """Counts per category, joint-count and mesh-size summaries of the samples behind `url`.

    Broken samples are counted and named, not fatal.
    """
    import webdataset as wds

    categories: Counter = Counter()
    joint_counts: list[int] = []
    vertex_counts: list[int] = []
    broken: list[str] = []
    dataset = wds.WebDataset(url, shardshuffle=False, handler=wds.warn_and_continue, empty_check=False)
    for sample in dataset:
        try:
            asset = decode_sample(sample)
        except SampleError as error:
            broken.append(str(error))
            continue
        categories[asset.category] += 1
        joint_counts.append(asset.rig.num_joints)
        vertex_counts.append(len(asset.vertices))
    summary = lambda values: {  # noqa: E731
        "min": int(np.min(values)), "max": int(np.max(values)),
        "mean": float(np.mean(values)), "median": float(np.median(values)),
    } if values else None
    return {
        "num_samples": len(joint_counts),
        "categories": dict(sorted(categories.items())),
        "joints": summary(joint_counts),
        "vertices": summary(vertex_counts),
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


def run_stats(url: str, out: Path) -> dict:
    """Write `stats.json`, `categories.png` and `joint_counts.png` for the shards at `url`."""
    out.mkdir(parents=True, exist_ok=True)
    stats = collect_stats(url)
    (out / "stats.json").write_text(json.dumps(stats, indent=2))
    plot_stats(stats, out)
    return stats
