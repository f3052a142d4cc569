"""`rig-lightning evaluate`: the rigging metrics of docs/metrics.md for a model on a set of shards.

Every sample is read once by the evaluation stream (`data.EvalStream`: the points, normals and
BFS order of validation, drawn from a generator seeded by (seed, asset key)), and scored three
ways, as RigNet does:

- skeleton metrics (`SkeletonMetrics`) on the skeleton generated from the points (best of
  `samples` by the model's log-probability of its choices; the batch's generator is seeded by
  `seed + batch index`);
- connectivity metrics (`ConnectivityMetrics`) on the parents predicted for the GT joints;
- skinning metrics (`SkinningMetrics`) on the asset's own mesh vertices, with weights predicted
  over the GT skeleton (vertex normals from the faces; weights below `skin_threshold` times a
  vertex's maximum are zeroed before scoring, RigNet's rule).

Outputs: `metrics.json` (the averages, settings and skip counts), `metrics.md` (a table) and
`gallery.png` (predicted vs ground-truth skeletons of the first shapes). Everything is in the
metric frame (the shards' frame), unscaled (papers print distances times 100).
"""

from __future__ import annotations

import json
import math
import sys
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from torchmetrics import MeanMetric

from rig_lightning.data import DataError, EvalStream, ExampleConfig, resolve_datasets
from rig_lightning.inference import generation_options, skin_vertices, vertex_normals
from rig_lightning.metrics import ConnectivityMetrics, SkeletonMetrics, SkinningMetrics
from rig_lightning.model import RigAnything, Skeleton
from rig_lightning.model_files import ModelError, load_model, resolve_model_path
from rig_lightning.training import unpad
from rig_lightning.viz import figure_to_png, skeleton_figure

# what metrics.md says each key means (docs/metrics.md)
DEFINITIONS = {
    "iou": "joint IoU (Dice form) of Hungarian-matched joints within the GT feature size",
    "precision": "matched joints / predicted joints",
    "recall": "matched joints / GT joints",
    "cd_j2j": "chamfer distance joint to joint",
    "cd_j2b": "chamfer distance joint to bone",
    "cd_b2b": "chamfer distance bone to bone",
    "edit_distance": "tree edit distance, generated vs GT skeleton",
    "predicted_joints": "generated joints per shape (all shapes)",
    "joint_count_error": "|generated joints - GT joints| per shape (all shapes): does it stop right?",
    "connectivity_accuracy": "GT joints: shared edges / predicted edges (Class. Acc.)",
    "connectivity_cd_b2b": "GT joints: CD-B2B with the predicted parents",
    "connectivity_edit_distance": "GT joints: tree edit distance (RigNet's ED)",
    "skin_precision": "GT skeleton: (vertex, joint) pairs with pred > 0 and GT > 0 / pred > 0",
    "skin_recall": "GT skeleton: same pairs / GT > 0",
    "skin_avg_l1": "GT skeleton: mean over vertices of the L1 weight error",
    "skin_max_l1": "GT skeleton: max over vertices of the L1 weight error",
    "num_shapes": "shapes evaluated",
    "num_invalid": "shapes with no generated joint (left out of the skeleton averages)",
}


@dataclass
class EvalOptions:
    """How the shapes are rigged and scored (see `evaluate` for each field)."""

    samples: int = 1
    seed: int = 0
    temperature: float = 1.0
    pointer_temperature: float | None = None  # None: `temperature`
    max_joints: int = 64
    skin_threshold: float = 0.5


class Evaluation:
    """The three metric groups over a data set, fed one batch at a time."""

    def __init__(self, model: RigAnything, options: EvalOptions):
        self.model, self.options = model, options
        self.skeleton = SkeletonMetrics()
        self.connectivity = ConnectivityMetrics()
        self.skinning = SkinningMetrics(rel_threshold=options.skin_threshold)
        self.predicted_joints, self.joint_count_error = MeanMetric(), MeanMetric()
        self.shown: list[tuple] = []  # (key, points, predicted, GT joints, GT parents) for the gallery

    @torch.no_grad()
    def update(self, batch: dict, generator: torch.Generator, show: int = 0) -> None:
        """Score one batch of the evaluation stream (built with `ExampleConfig(keep_mesh=True)`)."""
        model = self.model
        points, normals = batch["points"], batch["normals"]
        predicted = self.update_skeletons(batch, generator)
        gt_joints, gt_parents = zip(*(unpad(batch, i)[:2] for i in range(len(points))))
        self.connectivity.update(
            model.predict_parents(points, normals, list(gt_joints)), gt_joints, gt_parents
        )
        weights = [
            skin_vertices(
                model,
                points[i],
                normals[i],
                Skeleton(gt_joints[i], gt_parents[i]),
                vertices,
                vertex_normals(vertices.numpy(), faces.numpy()),
                influences=None,
            )
            for i, (vertices, faces) in enumerate(zip(batch["mesh_vertices"], batch["mesh_faces"]))
        ]
        self.skinning.update([torch.from_numpy(w) for w in weights], batch["mesh_skin"])
        for i in range(min(show, len(points))):
            self.shown.append(
                (batch["__key__"][i], points[i].numpy(), predicted[i], gt_joints[i], gt_parents[i])
            )

    @torch.no_grad()
    def update_skeletons(self, batch: dict, generator: torch.Generator) -> list[Skeleton]:
        """Generate the batch's skeletons and update the skeleton metrics and joint counts alone
        (no mesh needed); returns the generated skeletons."""
        model, options = self.model, self.options
        predicted = model.generate(
            batch["points"],
            batch["normals"],
            max_joints=options.max_joints,
            temperature=options.temperature,
            pointer_temperature=options.pointer_temperature,
            num_samples=options.samples,
            generator=generator,
        )
        gt_joints, gt_parents, tolerance = zip(*(unpad(batch, i) for i in range(len(predicted))))
        for skeleton, joints in zip(predicted, gt_joints):
            self.predicted_joints.update(len(skeleton.joints))
            self.joint_count_error.update(abs(len(skeleton.joints) - len(joints)))
        self.skeleton.update(
            [s.joints for s in predicted], [s.parents for s in predicted], gt_joints, gt_parents, tolerance
        )
        return predicted

    def compute(self) -> dict[str, float]:
        """Averages of every group; `num_shapes` is all shapes seen (the skeleton group's)."""
        values = {**self.skeleton.compute()}
        for name in ("predicted_joints", "joint_count_error"):
            values[name] = float(getattr(self, name).compute())
        for group in (self.connectivity, self.skinning):
            values |= {k: v for k, v in group.compute().items() if k != "num_shapes"}
        return values


def gallery_png(shown: list[tuple], path: Path) -> None:
    """Predicted (red) and ground-truth (green) skeletons over the points of each shown shape."""
    figure = skeleton_figure(
        [points for _, points, *_ in shown],
        [
            {"predicted": (p.joints.numpy(), p.parents.numpy()), "ground truth": (j.numpy(), q.numpy())}
            for _, _, p, j, q in shown
        ],
        titles=[key for key, *_ in shown],
    )
    figure_to_png(figure, path)


def metrics_markdown(metrics: dict, settings: dict, skipped: dict) -> str:
    """`metrics.md`: the metric table with what each value means, and the settings."""
    lines = [
        "# Evaluation",
        "",
        "Metric frame (longest bounding-box side 1), distances unscaled (papers print them x 100); "
        "definitions in docs/metrics.md.",
        "",
        "| metric | value | meaning |",
        "|---|---|---|",
        *(f"| `{k}` | {_number(v)} | {DEFINITIONS.get(k, '')} |" for k, v in metrics.items()),
        "",
        "Settings: " + ", ".join(f"{k} = {v}" for k, v in settings.items()) + ".",
    ]
    if skipped:
        lines += ["", "Skipped samples: " + ", ".join(f"{n} {reason}" for reason, n in skipped.items()) + "."]
    return "\n".join(lines) + "\n"


def _number(value: float) -> str:
    return "n/a" if value is None else f"{value:.4f}"


def _json_safe(metrics: dict[str, float]) -> dict[str, float | None]:
    return {k: None if isinstance(v, float) and math.isnan(v) else v for k, v in metrics.items()}


def listed_samples(data: str, split: str) -> int | None:
    """The samples of `split` that a dataset folder's index.json lists (the progress bar's total);
    None for a URL, a glob or a folder without an index."""
    index = Path(data).expanduser() / "index.json"
    if not index.is_file():
        return None
    counts = json.loads(index.read_text()).get("splits", {}).get(split, {})
    return counts.get("num_samples") if isinstance(counts, dict) else None


def evaluate(
    data: str,
    out: str | Path,
    model: str | None = None,
    samples: int | None = None,
    seed: int = 0,
    temperature: float | None = None,
    pointer_temperature: float | None = None,
    max_joints: int | None = None,
    split: str = "test",
    batch_size: int = 8,
    gallery: int = 4,
    skin_threshold: float = 0.5,
) -> int:
    """Score a model's generated skeletons, connectivity and skinning on every sample of DATA.

    Writes OUT/metrics.json, OUT/metrics.md and OUT/gallery.png.

    Args:
        data: shards: a dataset folder (its SPLIT shards are read), a WebDataset URL or a glob.
        out: the output folder (created if needed).
        model: an exported model folder or a .ckpt; default: the model shipped in the package.
        samples: candidate skeletons per shape; the highest `score` (mean log-probability of the
            model's choices: pointer points, parents, stop) wins. Default: the model's
            (generation.json), else 1.
        seed: seeds the point sampling (with each asset's key) and generation (with the batch index).
        temperature: noise scale of the joint diffusion sampler. Default: the model's, else 1.0.
        pointer_temperature: divisor of the joint pointer's logits (0: its most likely point).
            Default: the model's, else the temperature.
        max_joints: most generated joints; default: the model's limit.
        split: which split of a dataset folder to read.
        batch_size: shapes generated together.
        gallery: shapes drawn in gallery.png (0: no gallery).
        skin_threshold: weights below this times their vertex's maximum are zeroed (RigNet: 0.5).

    Returns the exit code (0).
    """
    from tqdm import tqdm

    if batch_size < 1:
        raise ModelError(f"--batch_size must be at least 1, got {batch_size}")
    model_path = resolve_model_path(model)
    network = load_model(model_path)
    options = EvalOptions(
        seed=seed,
        skin_threshold=skin_threshold,
        **generation_options(
            network,
            samples,
            temperature,
            pointer_temperature,
            max_joints,
            default_samples=EvalOptions.samples,
        ),
    )
    config = ExampleConfig(network.config.num_points, network.config.max_joints, keep_mesh=True)
    stream = EvalStream(split, resolve_datasets(data, split), config, batch_size, seed)
    evaluation = Evaluation(network, options)
    skipped: Counter = Counter()
    progress = tqdm(total=listed_samples(data, split), desc="evaluate", unit="shape", file=sys.stderr)
    for index, batch in enumerate(stream):
        batch_skipped = {k.split("/", 1)[1]: n for k, n in batch.pop("__skipped__").items()}
        skipped.update(batch_skipped)
        generator = torch.Generator().manual_seed(seed + index)
        evaluation.update(batch, generator, show=gallery - len(evaluation.shown))
        progress.update(len(batch["points"]) + sum(batch_skipped.values()))  # skipped ones are done too
    progress.close()
    metrics = evaluation.compute()
    if not metrics["num_shapes"]:
        raise DataError(f"{data}: no {split} sample could be evaluated (skipped: {dict(skipped) or 'none'})")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    settings = {
        "model": str(model_path),
        "data": data,
        "split": split,
        **asdict(options),
        "sampling_steps": network.config.sampling_steps,
    }
    report = {**_json_safe(metrics), "settings": settings, "skipped": dict(skipped)}
    (out / "metrics.json").write_text(json.dumps(report, indent=2) + "\n")
    (out / "metrics.md").write_text(metrics_markdown(_json_safe(metrics), settings, dict(skipped)))
    if evaluation.shown:
        gallery_png(evaluation.shown, out / "gallery.png")
    print(f"evaluated {int(metrics['num_shapes'])} shapes -> {out / 'metrics.json'}", file=sys.stderr)
    return 0
