"""How generated skeletons differ from the ground truth: by category, and in near-duplicate joints.

    python studies/generated_skeletons.py CKPT [--data data/synth2k] [--split val]
                                          [--shapes 110] [--temperature 0.2]
                                          [--pointer-temperature 0.6] [--drop R ...] [--out FILE]

Generates skeletons for the first `--shapes` shapes of the split as validation does (batches of
16 in the stream's order, each batch with a generator seeded 0, at `--temperature` for the
diffusion noise and `--pointer-temperature` for the joint pointer's choice) and prints:
- per category (the assets' `category`): shapes, mean joint counts of the ground truth (G) and
  of the generated skeletons (P), mean |P - G|, the share of shapes more than 3 joints short and
  long, and the mean joint IoU (docs/metrics.md);
- near-duplicate joints: joints closer than half the shape's median feature size to an earlier
  joint of the same skeleton, counted by how the earlier one is related to it in the tree
  (parent, sibling, grandparent, other), for the generated and the ground-truth skeletons, per
  joint of each. Joints that close are one joint to the IoU's tolerance: a generated skeleton
  with more of them than the ground truth places joints twice;
- with `--drop R ...`: joint IoU, CD-J2J and mean joint count when every generated joint within
  R (model frame) of an earlier joint of another branch (relation "other") is dropped after
  generation (children keep their joints; only the metrics on joints are computed).
"""

from __future__ import annotations

import argparse
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
import torch
import webdataset as wds

from rig_lightning.data import ExampleConfig
from rig_lightning.data.sources import resolve_datasets
from rig_lightning.data.streams import EvalStream
from rig_lightning.io.shards import decode_sample
from rig_lightning.metrics.functional import cd_j2j, joint_matching
from rig_lightning.model_files import load_model
from rig_lightning.training import unpad

RELATIONS = ("parent", "sibling", "grandparent", "other")
OFF_BY = 3  # joints short or long before a shape counts as such


def relation(parents: np.ndarray, joint: int, earlier: int) -> str:
    """How `earlier` is related to `joint` in the tree given by `parents`."""
    parent = parents[joint]
    if parent == earlier:
        return "parent"
    if parent == parents[earlier]:
        return "sibling"
    if parent >= 0 and parents[parent] == earlier:
        return "grandparent"
    return "other"


def nearest_earlier(joints: np.ndarray, parents: np.ndarray):
    """For every joint but the root: (joint, distance to the nearest earlier joint, its relation)."""
    for joint in range(1, len(joints)):
        distance = np.linalg.norm(joints[:joint] - joints[joint], axis=1)
        earlier = int(distance.argmin())
        yield joint, distance[earlier], relation(parents, joint, earlier)


def near_duplicates(joints: np.ndarray, parents: np.ndarray, radius: float) -> Counter:
    """Joints within `radius` of an earlier joint, by the relation of the nearest such one."""
    return Counter(kind for _, distance, kind in nearest_earlier(joints, parents) if distance < radius)


def without_other_duplicates(joints: np.ndarray, parents: np.ndarray, radius: float) -> np.ndarray:
    """The joints less those within `radius` of an earlier joint of another branch."""
    keep = [0] + [
        joint
        for joint, distance, kind in nearest_earlier(joints, parents)
        if distance >= radius or kind != "other"
    ]
    return joints[keep]


def categories(data: str, split: str) -> dict[str, str]:
    """Asset key -> category for every asset of the split."""
    found = {}
    for urls in resolve_datasets(data, split):
        for sample in wds.WebDataset(urls, shardshuffle=False, empty_check=False):
            asset = decode_sample(sample)
            found[asset.key] = asset.category
    return found


@torch.no_grad()
def compare(
    model, stream, shapes: int, temperatures: tuple[float, float], category: dict[str, str], drop: list[float]
) -> str:
    """The tables of the module docstring, as markdown."""
    by_category = defaultdict(list)  # category -> [(G, P, IoU)]
    duplicates = {"generated": Counter(), "ground truth": Counter()}
    joints_seen = Counter()
    dropped = {radius: [] for radius in [0.0, *drop]}  # radius -> [(IoU, CD-J2J, P)]
    done = 0
    for batch in stream:
        count = min(len(batch["points"]), shapes - done)
        points, normals = batch["points"][:count], batch["normals"][:count]
        predicted = model.generate(
            points,
            normals,
            max_joints=model.config.max_joints,
            temperature=temperatures[0],
            pointer_temperature=temperatures[1],
            generator=torch.Generator().manual_seed(0),
        )
        for i, skeleton in enumerate(predicted):
            gt_joints, gt_parents, tolerance = (x.numpy() for x in unpad(batch, i))
            joints, parents = skeleton.joints.numpy(), skeleton.parents.numpy()
            iou = joint_matching(joints, gt_joints, tolerance)["iou"] if len(joints) else 0.0
            by_category[category[batch["__key__"][i]]].append((len(gt_joints), len(joints), iou))
            radius = float(np.median(tolerance)) / 2
            for name, (j, p) in {
                "generated": (joints, parents),
                "ground truth": (gt_joints, gt_parents),
            }.items():
                duplicates[name] += near_duplicates(j, p, radius)
                joints_seen[name] += len(j)
            for drop_radius, scores in dropped.items():
                kept = without_other_duplicates(joints, parents, drop_radius) if len(joints) else joints
                if len(kept):
                    scores.append(
                        (
                            joint_matching(kept, gt_joints, tolerance)["iou"],
                            cd_j2j(kept, gt_joints),
                            len(kept),
                        )
                    )
        done += count
        if done >= shapes:
            break

    lines = ["| category | shapes | G | P | abs(P - G) | short | long | IoU |", "|" + "---|" * 8]
    by_category["all"] = [row for rows in by_category.values() for row in rows]
    for name in sorted(by_category, key=lambda name: (name == "all", name)):
        g, p, iou = np.array(by_category[name], dtype=float).T
        lines.append(
            f"| {name} | {len(g)} | {g.mean():.1f} | {p.mean():.1f} | "
            f"{np.abs(p - g).mean():.1f} | {np.mean(p < g - OFF_BY):.2f} | "
            f"{np.mean(p > g + OFF_BY):.2f} | {iou.mean():.3f} |"
        )
    lines += [
        "",
        "near-duplicate joints per joint, by the relation of the earlier one:",
        "",
        "| skeletons | joints | " + " | ".join(RELATIONS) + " | all |",
        "|" + "---|" * 7,
    ]
    for name, found in duplicates.items():
        total = joints_seen[name]
        cells = [f"{found[r] / total:.3f}" for r in RELATIONS] + [f"{sum(found.values()) / total:.3f}"]
        lines.append(f"| {name} | {total} | " + " | ".join(cells) + " |")
    if drop:
        lines += [
            "",
            "generated joints within R of another branch's joint dropped (R = 0: none):",
            "",
            "| R | IoU | CD-J2J | P |",
            "|---|---|---|---|",
        ]
        for drop_radius, scores in dropped.items():
            iou, cd, count = np.array(scores).mean(0)
            lines.append(f"| {drop_radius:g} | {iou:.3f} | {cd:.4f} | {count:.1f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", help="a .ckpt or an exported model folder")
    parser.add_argument("--data", default="data/synth2k")
    parser.add_argument("--split", default="val")
    parser.add_argument("--shapes", type=int, default=110)
    parser.add_argument("--temperature", type=float, default=0.2)
    parser.add_argument("--pointer-temperature", type=float, default=0.6)
    parser.add_argument("--drop", type=float, nargs="*", default=[], metavar="R")
    parser.add_argument("--out", type=Path, default=None, help="also write the tables here")
    args = parser.parse_args()

    model = load_model(args.checkpoint).eval()
    config = ExampleConfig(model.config.num_points, model.config.max_joints)
    stream = EvalStream(args.split, resolve_datasets(args.data, args.split), config, 16, 0)
    report = compare(
        model,
        stream,
        args.shapes,
        (args.temperature, args.pointer_temperature),
        categories(args.data, args.split),
        args.drop,
    )
    heading = (
        f"{args.checkpoint}: first {args.shapes} shapes of {args.data} ({args.split}), "
        f"temperature {args.temperature}, pointer temperature {args.pointer_temperature}"
    )
    print(heading + "\n\n" + report)
    if args.out:
        args.out.write_text(heading + "\n\n" + report + "\n")


if __name__ == "__main__":
    main()
