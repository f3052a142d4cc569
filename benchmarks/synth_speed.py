"""How fast is `rig-data synth`? Assets/s of `run_synth` with 1 and 2 worker processes (shard
writing included), the time 10,000 assets take on 2 cores at that rate (target: well under an
hour), and the time per asset of every category.

    python benchmarks/synth_speed.py [--num 210] [--per-category 10] [--rounds 2] [--seed 0]

The same `--num` assets (same seed) are made with each worker count, alternating for `--rounds`
rounds, so the rates compare like with like; the pool's start-up (spawned workers import numpy,
scipy and torch) is included. On a machine shared with other jobs wall-clock rates depend on the
load, so the CPU seconds per asset (this process and its workers) are printed too: 2 / that is
the rate 2 idle cores would reach. The figures for this machine are in docs/synthetic_data.md.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import tempfile
import time
from pathlib import Path

import numpy as np

from data_tools.synth import CATEGORIES, generate_asset, run_synth

TARGET_ASSETS = 10_000


def category_times(per_category: int, seed: int) -> None:
    """Seconds per asset of each category, generated in this process (no shard writing)."""
    print(f"per category, {per_category} assets each, one process:")
    print(f"  {'category':12s} {'s/asset':>8s} {'min':>6s} {'max':>6s} {'joints':>7s} {'vertices':>9s}")
    for category in CATEGORIES:
        seconds, joints, vertices = [], [], []
        for index in range(per_category):
            start = time.perf_counter()
            asset = generate_asset(seed, index, category)
            seconds.append(time.perf_counter() - start)
            joints.append(asset.rig.num_joints)
            vertices.append(len(asset.vertices))
        print(
            f"  {category:12s} {np.mean(seconds):8.3f} {min(seconds):6.3f} {max(seconds):6.3f} "
            f"{np.mean(joints):7.1f} {np.mean(vertices):9.0f}"
        )


def cpu_seconds() -> float:
    """User + system CPU time of this process and of its finished (waited-for) children."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def synth_rate(num: int, seed: int, workers: int, out: Path) -> tuple[float, float]:
    """Assets/s of `run_synth` (generation and shard writing) with `workers` processes, and
    the CPU seconds it spent per asset."""
    wall, cpu = time.perf_counter(), cpu_seconds()
    run_synth(out, num=num, seed=seed, shard_size=64, workers=workers)
    wall, cpu = time.perf_counter() - wall, cpu_seconds() - cpu
    size = sum(path.stat().st_size for path in out.glob("*.tar")) / 2**20
    print(
        f"  {workers} worker(s): {num} assets in {wall:.1f} s = {num / wall:.2f} assets/s, "
        f"{cpu / num:.3f} CPU s/asset ({size:.1f} MiB of shards), load {os.getloadavg()[0]:.1f}"
    )
    return num / wall, cpu / num


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--num", type=int, default=210, help="assets per run_synth measurement")
    parser.add_argument("--per-category", type=int, default=10)
    parser.add_argument("--rounds", type=int, default=2, help="measurements per worker count")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print(
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"load average {os.getloadavg()[0]:.2f} at start"
    )
    category_times(args.per_category, args.seed)
    print(f"run_synth, {args.num} assets:")
    runs = {1: [], 2: []}
    with tempfile.TemporaryDirectory() as scratch:
        for round_ in range(args.rounds):
            for workers, measured in runs.items():
                measured.append(
                    synth_rate(args.num, args.seed, workers, Path(scratch) / f"{workers}_{round_}")
                )
    best = {workers: max(rate for rate, _ in measured) for workers, measured in runs.items()}
    cpu = np.median([cost for _, cost in runs[2]])
    print(
        f"best rates: 1 worker {best[1]:.2f}, 2 workers {best[2]:.2f} assets/s; speed-up {best[2] / best[1]:.2f}x"
    )
    print(
        f"{TARGET_ASSETS} assets with 2 workers: {TARGET_ASSETS / best[2] / 60:.0f} min at the best measured rate, "
        f"{TARGET_ASSETS * cpu / 2 / 60:.0f} min on 2 idle cores ({cpu:.3f} CPU s/asset); target: well under 60"
    )
    print(f"load average {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
