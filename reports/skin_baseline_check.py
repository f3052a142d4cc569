"""Why the nearest-bone skinning baseline scores as it does on the synthetic set: per category,
how often its joint is the GT's heaviest joint, and the skin avg L1 of the best any one-hot rule
can do (weight 1 on the GT's own heaviest joint: L1 = 2 x (1 - the largest GT weight) per vertex).

It reads the first shapes of each category the way the report's `score_baselines` does (one shard
per category, the evaluation stream, the same metric), printing one row per category and the
whole sample; the numbers quoted in baselines.py's docstring come from its default run:

    nice -n 19 python reports/skin_baseline_check.py  # data/synthetic_test, 2 shapes a category
"""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

import numpy as np
from baselines import BATCH_SIZE, nearest_bone_weights
from categories import SKIN_TOLERANCE, split_by_category

from rig_lightning.data import EvalStream, ExampleConfig, resolve_datasets
from rig_lightning.metrics import functional as F
from rig_lightning.training import unpad

ROOT = Path(__file__).resolve().parent.parent
SAMPLED_POINTS = 128  # the stream samples input points too; the mesh vertices do not depend on them
EVAL_SEED = 0  # the report's
COLUMNS = (
    "shapes",
    "argmax_agree",
    "gt_is_parent",
    "gt_is_child",
    "unweighted",
    "gt_max_weight",
    "nearest_l1",
    "one_hot_l1",
)


def shape_stats(vertices: np.ndarray, joints: np.ndarray, parents: np.ndarray, gt: np.ndarray) -> dict:
    """One shape's row. Over its scored vertices (GT rows summing to 1), the fractions whose
    nearest-bone joint is the GT's heaviest joint (`argmax_agree`), a child of it (`gt_is_parent`),
    its parent (`gt_is_child`), or a joint the GT weights nowhere on the shape (`unweighted`: an end
    marker such as a head's tip); the mean largest GT weight; the skin avg L1 of nearest bone and
    of the one-hot of the GT's heaviest joint."""
    pred = nearest_bone_weights(vertices, joints, parents)
    valid = np.abs(gt.sum(1) - 1) <= SKIN_TOLERANCE
    gt_joint, pred_joint = gt[valid].argmax(1), pred[valid].argmax(1)
    one_hot = np.zeros_like(gt)
    one_hot[np.arange(len(gt)), gt.argmax(1)] = 1
    return {
        "argmax_agree": float(np.mean(gt_joint == pred_joint)),
        "gt_is_parent": float(np.mean(parents[pred_joint] == gt_joint)),
        "gt_is_child": float(np.mean(parents[gt_joint] == pred_joint)),
        "unweighted": float(np.mean(~(gt > 0).any(0)[pred_joint])),
        "gt_max_weight": float(gt[valid].max(1).mean()),
        "nearest_l1": F.skinning_scores(pred, gt)["avg_l1"],
        "one_hot_l1": F.skinning_scores(one_hot, gt)["avg_l1"],
    }


def category_rows(shard: str, max_joints: int) -> list[dict]:
    """`shape_stats` of every shape with GT skin in one category's shard, read as the report reads it."""
    config = ExampleConfig(SAMPLED_POINTS, max_joints, keep_mesh=True)
    rows = []
    for batch in EvalStream("test", resolve_datasets(shard, "test"), config, BATCH_SIZE, EVAL_SEED):
        for i, (vertices, gt) in enumerate(zip(batch["mesh_vertices"], batch["mesh_skin"])):
            joints, parents, _ = unpad(batch, i)
            row = shape_stats(vertices.numpy(), joints.numpy(), parents.numpy(), gt.numpy())
            if not math.isnan(row["nearest_l1"]):  # no scored vertex: skipped, as SkinningMetrics does
                rows.append(row)
    return rows


def mean_row(rows: list[dict]) -> dict:
    """The shape-mean of every column, as SkinningMetrics averages over shapes."""
    return {"shapes": len(rows)} | {key: float(np.mean([row[key] for row in rows])) for key in COLUMNS[1:]}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "--data", default=str(ROOT / "data" / "synthetic_test" / "*.tar"), help="shards (read)"
    )
    parser.add_argument("--per-category", type=int, default=2, help="first shapes of each category")
    parser.add_argument(
        "--max-joints", type=int, default=64, help="the shipped model's; larger rigs are skipped"
    )
    args = parser.parse_args(argv)
    table: dict[str, dict] = {}
    everything: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="skin_check_") as folder:
        split = split_by_category(resolve_datasets(args.data, "test")[0], Path(folder), args.per_category)
        for category, entry in split["categories"].items():
            rows = category_rows(entry["shards"], args.max_joints)
            everything += rows
            table[category] = mean_row(rows)
    table["all"] = mean_row(everything)
    print(f"{'category':<12}" + "".join(f"{c:>14}" for c in COLUMNS))
    for name, row in table.items():
        print(f"{name:<12}{row['shapes']:>14d}" + "".join(f"{row[c]:>14.3f}" for c in COLUMNS[1:]))
    for problem in split["unreadable"]:
        print(f"unreadable: {problem}")


if __name__ == "__main__":
    main()
