"""docs/RESULTS.md and its training-curve figure, from the files `reports/results.py evaluate`
wrote (results/report/) and the shipped run's CSV log (results/shipped/metrics.csv)."""
from __future__ import annotations

import csv
import math
from pathlib import Path

# (key, label, target, True when higher is better), in the metric frame; the targets are about the
# paper's own figures for its method (DOI 10.1145/3731149: IoU 0.77, CD-J2J 0.034, CD-B2B 0.020,
# connectivity accuracy 0.965), rounded, and skinning L1 below its 0.43
TARGETS = (
    ("iou", "joint IoU", 0.80, True),
    ("precision", "joint precision", 0.80, True),
    ("recall", "joint recall", 0.80, True),
    ("cd_j2j", "CD-J2J", 0.03, False),
    ("cd_j2b", "CD-J2B", None, False),
    ("cd_b2b", "CD-B2B", 0.02, False),
    ("connectivity_accuracy", "connectivity accuracy (GT joints)", 0.95, True),
    ("skin_avg_l1", "skinning avg L1 (GT skeleton)", 0.35, False),
)
SKELETON_COLUMNS = ("iou", "precision", "recall", "cd_j2j", "cd_j2b", "cd_b2b", "edit_distance",
                    "predicted_joints", "joint_count_error")
RUNS = {  # name -> what the run is
    "shipped": "diffusion head, normals, pose augmentation (the shipped model)",
    "reference": "the same recipe, trained for the ablations' budget",
    "l2_head": "L2 regression head instead of diffusion",
    "no_normals": "no normals (points only)",
    "no_pose_augmentation": "no pose augmentation",
}
OTHER_SEED_RUN = "shipped_other_seed"  # the shipped model evaluated with a second seed (results.py)
CURVES = (("train/loss", "training loss"), ("val/cd_j2j", "validation CD-J2J"),
          ("val/iou", "validation joint IoU"), ("val/joint_count_error", "validation |joints - GT joints|"))


def _number(value) -> str:
    return "n/a" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:.3f}"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header), *("| " + " | ".join(r) + " |" for r in rows)]


def target_rows(shipped: dict, baselines: dict) -> list[list[str]]:
    """Shipped value, target, met or not, and by how much, for each metric with a target."""
    rows = []
    for key, label, target, higher in TARGETS:
        value = shipped[key]
        if target is None:
            rows.append([label, _number(value), "-", "-", "-"])
            continue
        met = value >= target if higher else value <= target
        gap = f"{abs(value - target):.3f} {'above' if value > target else 'below'}"
        rows.append([label, _number(value), f"{'>=' if higher else '<='} {target}", "yes" if met else "no",
                     "-" if met else gap])
    nearest = baselines["nearest_bone"]["skin_avg_l1"]
    below = shipped["skin_avg_l1"] < nearest
    rows.append(["skinning avg L1 below the nearest-bone baseline", _number(shipped["skin_avg_l1"]),
                 f"< {nearest:.3f}", "yes" if below else "no",
                 "-" if below else f"{shipped['skin_avg_l1'] - nearest:.3f} above"])
    return rows


def ablation_section(metrics: dict, recipe_steps: int) -> list[str]:
    trained = [name for name in RUNS if name in metrics]
    missing = [name for name in RUNS if name not in metrics and name not in ("shipped", "reference")]
    budgets = sorted({metrics[name]["settings"]["steps"] for name in trained})
    lines = [
        "## The paper's ablations", "",
        "Each ablation is the shipped recipe (`configs/synthetic_small.yaml` with the `small` network "
        "as the shipped model has it: 256 points, width 256, no joint pointer) with one change, trained "
        "for the same number of steps (batch 16, the same cosine schedule); `reference` is the unchanged "
        f"recipe when that budget is shorter than the shipped model's {recipe_steps} steps. Budgets in "
        f"this table: {', '.join(map(str, budgets))} steps. Their CSV logs and configs are in "
        "`results/ablations/`.", "",
        *_table(["run", "steps", "sampling steps", "IoU", "prec.", "rec.", "CD-J2J", "CD-J2B", "CD-B2B", "ED",
                 "joints", "abs(joints - GT)"],
                [[f"`{name}`: {RUNS[name]}", str(metrics[name]["settings"]["steps"]),
                  str(metrics[name]["settings"].get("sampling_steps", "?")),
                  *(_number(metrics[name][key]) for key in SKELETON_COLUMNS)] for name in trained]),
    ]
    other = metrics.get(OTHER_SEED_RUN)
    if other:
        shipped = metrics["shipped"]
        lines += ["", f"Noise: the shipped model evaluated again with seed {other['settings']['seed']} (other "
                  f"input points, other diffusion noise) scores IoU {_number(other['iou'])} (against "
                  f"{_number(shipped['iou'])}), CD-J2J {_number(other['cd_j2j'])} ({_number(shipped['cd_j2j'])}) "
                  f"and {_number(other['predicted_joints'])} joints ({_number(shipped['predicted_joints'])}): "
                  "differences between rows of that size are within the noise of one evaluation."]
    if missing:
        lines += ["", "Not trained yet: " + ", ".join(f"`{name}`" for name in missing)
                  + " (`python reports/results.py ablations` trains them: about 2 hours each on 2 CPU "
                  "cores at the shipped budget, or `--steps N` for a shorter shared budget)."]
    diffusion = metrics.get("reference", metrics["shipped"])
    l2 = metrics.get("l2_head")
    if l2 and l2["settings"]["steps"] == diffusion["settings"]["steps"]:
        lines += ["", f"Diffusion head against L2 head on the same budget: {diffusion['iou'] / l2['iou']:.2f}x "
                  "the joint IoU (the paper saw about 2x)."]
    plain = metrics.get("no_pose_augmentation")
    if plain and plain["settings"]["steps"] == diffusion["settings"]["steps"]:
        lines += ["", f"Without pose augmentation the joint IoU is {_number(plain['iou'])} against "
                  f"{_number(diffusion['iou'])} with it. Every test shape is as the generator built it (the "
                  "generator already varies the rest pose), as every training shape is without augmentation; "
                  "augmentation adds skinned deformations (random joint rotations, as in the posed gallery "
                  "below) that this split does not contain, so it cannot show what augmentation is for, and "
                  "with it part of the budget goes to inputs the test does not have."]
    return lines + ["", "Each row is one training run: the noise of an evaluation is measured above, the spread "
                    "between training runs of different seeds is not.", ""]


def skinning_section(metrics: dict, baselines: dict) -> list[str]:
    rows = [[f"`{name}` (predicted weights)", *(_number(metrics[name][f"skin_{k}"])
                                                for k in ("precision", "recall", "avg_l1", "max_l1"))]
            for name in RUNS if name in metrics]
    nearest = baselines["nearest_bone"]
    rows.append(["nearest bone (one-hot, Euclidean distance to bone segments)",
                 *(_number(nearest[f"skin_{k}"]) for k in ("precision", "recall", "avg_l1", "max_l1"))])
    rows.append(["Blender automatic weights (bone heat)", *["not measured"] * 4])
    return [
        "## Skinning with the GT skeleton", "",
        "Weights over the GT joints on every vertex of the test meshes; predictions sparsified with "
        "RigNet's rule (weights below 0.5 x the vertex's maximum zeroed). The nearest-bone rule is the "
        "distance the synthetic ground truth itself is blended from (`data_tools/synth/skinning.py`), "
        "so on this data it is a strong baseline; bone heat needs `bpy` "
        + ("(installed, but no bone-heat runner is written yet)." if baselines["bpy_installed"]
           else "(not installable on this machine)."), "",
        *_table(["method", "precision", "recall", "avg L1", "max L1"], rows), "",
    ]


def connectivity_section(metrics: dict, baselines: dict) -> list[str]:
    keys = ("connectivity_accuracy", "connectivity_cd_b2b", "connectivity_edit_distance")
    rows = [[f"`{name}`", *(_number(metrics[name][k]) for k in keys)] for name in RUNS if name in metrics]
    tree = baselines["spanning_tree"]
    rows.append(["minimum spanning tree of the GT joints (rooted at the GT root)", *(_number(tree[k]) for k in keys)])
    return [
        "## Connectivity with GT joints", "",
        "The connectivity head picks each GT joint's parent given the GT joints before it (BFS order); "
        "the paper reports 0.965 / 0.001 / 2.150 on its data.", "",
        *_table(["method", "class. acc.", "CD-B2B", "ED"], rows), "",
    ]


def results_markdown(metrics: dict, baselines: dict, test: dict, recipe_steps: int) -> str:
    """The whole report."""
    shipped = metrics["shipped"]
    settings = shipped["settings"]
    lines = [
        "# Results", "",
        "<!-- written by `python reports/results.py report`; do not edit by hand -->", "",
        "The shipped model (`rig_lightning/assets/model`, the `small` preset as it was before the joint "
        "pointer and the narrower network of 128 points, docs/learning_speed.md; "
        f"{settings['steps']} steps of "
        "`configs/synthetic_small.yaml` on the train split of 2,000 creatures of seed 1, about 2 hours on "
        "2 CPU cores; log "
        "and config in `results/shipped/`) and its ablations and baselines, on "
        f"{test['shapes']} synthetic test shapes drawn with seed {test['seed']}, which no training run "
        f"uses (categories: {', '.join(test['categories'])}). Rebuild everything with "
        "`python reports/results.py all`; the numbers are in `results/report/`.", "",
        "Frame of docs/metrics.md (longest bounding-box side 1), distances unscaled (papers "
        f"print them x 100). One skeleton per shape (samples = {settings['samples']}, temperature "
        f"{settings['temperature']}, seed {settings['seed']}, {settings.get('sampling_steps', '?')} diffusion "
        "sampling steps per joint); `rig` keeps the best of 4 candidates by default, so its skeletons can "
        f"be slightly better than these. {int(shipped['num_invalid'])} of "
        f"{int(shipped['num_shapes'])} shapes got no joint.", "",
        "## The shipped model against the targets", "",
        *_table(["metric", "shipped", "target", "met", "gap"], target_rows(shipped, baselines)), "",
        f"For scale, random surface points (as many as the GT joints) score CD-J2J "
        f"{_number(baselines['random_points']['cd_j2j'])} and joint IoU {_number(baselines['random_points']['iou'])}. "
        f"Generated skeletons have {_number(shipped['predicted_joints'])} joints on average and miss the "
        f"GT count by {_number(shipped['joint_count_error'])} joints per shape; tree edit distance "
        f"{_number(shipped['edit_distance'])}.", "",
        "![training curves](images/results_training.png)", "",
        *ablation_section(metrics, recipe_steps),
        *skinning_section(metrics, baselines),
        *connectivity_section(metrics, baselines),
        "## Gallery", "",
        "One test shape of every category (generated skeleton red, ground truth green, over the 256 "
        "input points), then test shapes posed by the training augmentation (random rotations of up to "
        "45 degrees per joint).", "",
        "![every category](images/results_gallery.png)", "",
        "![posed inputs](images/results_posed.png)", "",
        *GAP_NOTES,
    ]
    return "\n".join(lines) + "\n"


GAP_NOTES = [
    "## Why the targets are missed, and what would close the gap", "",
    "- What was tried (docs/learning_speed.md, with every run's CSV in results/learning_speed/curves/): the v "
    "target, cheaper heads, lr 1e-3, the end-of-skeleton joint outside every shape; isolating tests "
    "showed the diffusion head alone learns its job in a few hundred steps and that the first hour "
    "is limited by optimisation speed, not by data or generalisation.",
    "- The weak part is the stop decision: skeletons end too early or too late (the joint-count "
    "error above), and a skeleton of the wrong length cannot reach a high IoU even when every "
    "joint it places is good. A head that predicts the joint count (or the joints still to come), "
    "or training the stop on the model's own generated prefixes, would attack it directly.",
    "- Longer training and a larger preset: the validation curves were still improving, slowly, when "
    "the cosine schedule ended; the paper trains a 12-layer, 1024-wide network for days on GPUs. A "
    "GPU run of the `paper` preset on more synthetic assets is the obvious next step.",
    "",
]


def training_curves_png(log: Path, path: Path) -> None:
    """The shipped run's training loss and validation metrics against the step (CSVLogger log)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(log, newline="") as f:
        rows = list(csv.DictReader(f))
    fig, axes = plt.subplots(1, len(CURVES), figsize=(4 * len(CURVES), 3))
    for ax, (key, title) in zip(axes, CURVES):
        points = [(int(row["step"]), float(row[key])) for row in rows if row.get(key)]
        if points:
            ax.plot(*zip(*points), lw=1, marker=".", ms=3)
        if key == "val/cd_j2j":
            chance = [(int(row["step"]), float(row["val/random_cd_j2j"])) for row in rows if row.get("val/random_cd_j2j")]
            if chance:
                ax.plot(*zip(*chance), lw=1, ls="--", color="0.5", label="random surface points")
                ax.legend(fontsize=7)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("step", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    plt.close(fig)
