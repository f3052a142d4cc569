"""Time the metrics: all skeleton metrics on a batch of random tree skeletons, and feature_size.

Run: ``python benchmarks/metrics.py [--batch 32] [--joints 64] [--repeats 5]``. Prints seconds per
batch for ``SkeletonMetrics.update`` (every skeleton metric), the share of the tree edit distance
(pure-Python ``apted``) in it, and the seconds of one ``feature_size`` call (the per-asset cost at
shard-writing time) on a 20,480-face mesh. docs/metrics.md records the figures with the machine.
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import torch
import trimesh

from rig_lightning.metrics import SkeletonMetrics
from rig_lightning.metrics.functional import feature_size, tree_edit_distance


def random_skeleton(num_joints: int, generator: torch.Generator):
    """A random tree in the metric frame, ``(joints [K, 3], parents [K])``: each joint hangs from
    an earlier one by a bone of length 0.02 to 0.12 (4 to 24 samples)."""
    parents = [-1]
    joints = torch.zeros(num_joints, 3)
    for k in range(1, num_joints):
        parents.append(int(torch.randint(0, k, (1,), generator=generator)))
        direction = torch.nn.functional.normalize(torch.randn(3, generator=generator), dim=0)
        length = 0.02 + 0.1 * torch.rand((), generator=generator)
        joints[k] = joints[parents[k]] + length * direction
    return joints, torch.tensor(parents)


def best_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def machine() -> str:
    cpuinfo = Path("/proc/cpuinfo")
    names = (
        [
            line.split(":", 1)[1].strip()
            for line in cpuinfo.read_text().splitlines()
            if line.startswith("model name")
        ]
        if cpuinfo.exists()
        else []
    )
    cpu = names[0] if names else platform.machine()
    return (
        f"{cpu}, {torch.get_num_threads()} threads, python {platform.python_version()}, "
        f"torch {torch.__version__}, trimesh {trimesh.__version__}, "
        f"embree {'yes' if trimesh.ray.has_embree else 'no'}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--joints", type=int, default=64)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    generator = torch.Generator().manual_seed(0)
    pred = [random_skeleton(args.joints, generator) for _ in range(args.batch)]
    gt = [random_skeleton(args.joints, generator) for _ in range(args.batch)]
    tolerance = [torch.full((args.joints,), 0.05)] * args.batch
    batch = (*map(list, zip(*pred)), *map(list, zip(*gt)), tolerance)

    skeleton = best_time(lambda: SkeletonMetrics().update(*batch), args.repeats)
    trees = [(p[1], g[1]) for p, g in zip(pred, gt)]
    ted = best_time(lambda: [tree_edit_distance(p, g) for p, g in trees], args.repeats)
    mesh = trimesh.creation.icosphere(subdivisions=5, radius=0.5)  # 20,480 faces
    joints, parents = gt[0]
    rays = best_time(lambda: feature_size(mesh.vertices, mesh.faces, joints, parents), args.repeats)

    print(f"machine: {machine()}")
    print(
        f"skeleton metrics, batch {args.batch} x {args.joints} joints: {skeleton:.3f} s/batch "
        f"({1e3 * skeleton / args.batch:.1f} ms/shape, best of {args.repeats})"
    )
    print(f"  of which tree edit distance: {ted:.3f} s/batch ({100 * ted / skeleton:.0f}%)")
    print(f"feature_size, {len(mesh.faces)} faces x {args.joints} joints: {rays:.3f} s/asset")


if __name__ == "__main__":
    main()
