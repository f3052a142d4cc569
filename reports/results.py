"""Rebuild the results report (docs/RESULTS.md and docs/images/results_*.png) from scratch.

    python reports/results.py all        # the four steps below, in order
    python reports/results.py data       # training data (2000 of seed 1), test split (200 of seed 99)
    python reports/results.py ablations  # train the paper's ablations (resumes a stopped run)
    python reports/results.py evaluate   # every model and baseline on the test split
    python reports/results.py report     # the report, from the files `evaluate` wrote

The shipped model (`rig_lightning/assets/model`) was trained by `rig-lightning fit --config
configs/synthetic_small.yaml` on `rig-data synth --out data/synthetic --num 2000 --seed 1`,
before the `small` preset had the joint pointer and 128 points at width 128 (so the ablations
train the recipe with `recipe_as_shipped()`: 256 points, width 256, no pointer, joint scale 4); its
training log and config are in results/shipped/. The test split is drawn with seed 99, which no
training run uses (an asset is drawn from the generator seeded by (seed, index), so no test shape
is a training shape).

- `ablations` trains the recipe of the shipped model with one change each (the L2 regression
  head, no normals, no pose augmentation) for `--steps` steps (default 1200, the budget of the
  committed report: the four runs take about 1 h 40 min on 2 CPU cores); with a budget other than
  the shipped run's 6000 steps the unchanged recipe is trained too (`reference`), so that the
  ablations are compared with a run of the same budget. Runs go to runs/ablations/<name>/ (not in git); their
  CSV logs and configs are copied to results/ablations/<name>/, paths in them repository-relative.
- `evaluate` runs `rig-lightning evaluate` for the shipped model and every trained ablation
  (results/report/<name>/metrics.json; the shipped model also with a second seed, to show the
  noise of one evaluation), scores the baselines (`baselines.py`) and draws the
  galleries: one test shape of every category, and posed (augmented) test shapes.
- `report` writes docs/RESULTS.md (`results_markdown.py`) and the training-curve figure.
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import shutil
import subprocess
import sys
from pathlib import Path

import torch
from baselines import score_baselines
from results_markdown import OTHER_SEED_RUN, results_markdown, training_curves_png
from webdataset.tariterators import tarfile_samples

from data_tools.synth.generate import CATEGORIES, run_synth
from rig_lightning.data import ExampleConfig, collate, resolve_datasets
from rig_lightning.data.examples import key_generator, make_example
from rig_lightning.evaluate import evaluate
from rig_lightning.export import (CONFIG_FILE, config_from_dict, load_model, read_checkpoint,
                                  shipped_model_dir)
from rig_lightning.model import PRESETS
from rig_lightning.io.shards import decode_sample
from rig_lightning.viz import figure_to_png, skeleton_figure

ROOT = Path(__file__).resolve().parent.parent
TRAIN_DATA = ROOT / "data" / "synthetic"  # the recipe's data (configs/synthetic_small.yaml)
TRAIN_SHAPES, TRAIN_SEED = 2000, 1
TEST_DATA = ROOT / "data" / "results_test"
TEST_SHAPES, TEST_SEED = 200, 99
RECIPE = ROOT / "configs" / "synthetic_small.yaml"
RECIPE_STEPS = 6000  # the shipped run's trainer.max_steps


def recipe_as_shipped() -> list[str]:
    """The CLI overrides that turn the recipe's `small` network into the shipped model's: the
    fields of its config (config.json, with the defaults of fields it predates, as it loads)
    that differ from the preset. The shipped model (and so the committed report) predates the
    joint pointer, the 128-point network and the noisy prefix of `small`, and every run of the
    report trains the recipe as the shipped model was trained."""
    path = shipped_model_dir() / CONFIG_FILE
    shipped = dataclasses.asdict(config_from_dict(json.loads(path.read_text()), path))
    preset = dataclasses.asdict(PRESETS["small"])
    return [f"--model.network.{name}={json.dumps(value)}" for name, value in shipped.items()
            if value != preset[name]]


ABLATION_STEPS = 1200  # each ablation run's budget in the committed report (6000: ~2 h each)
ABLATION_RUNS = ROOT / "runs" / "ablations"
ABLATION_LOGS = ROOT / "results" / "ablations"  # their CSV logs and configs, kept in git
REPORT_DATA = ROOT / "results" / "report"
SHIPPED_LOG = ROOT / "results" / "shipped"
DOC = ROOT / "docs" / "RESULTS.md"
IMAGES = ROOT / "docs" / "images"
# the table of the paper's ablations: the option each changes in the recipe
ABLATIONS = {
    "l2_head": ["--model.network.joint_head=l2"],
    "no_normals": ["--model.network.use_normals=false"],
    "no_pose_augmentation": ["--data.pose_probability=0"],
}
POSED_SHAPES, POSE_ANGLE = 4, 45.0
EVAL_SEED = 0


def test_urls() -> str:
    """Every shard of the test data set (all three of its splits: none of it was trained on)."""
    return str(TEST_DATA / "*.tar")


# ---------------------------------------------------------------------------------------------
# Steps


def make_data(_args) -> None:
    """The recipe's training data and the test split, each written once (delete a folder to draw
    it again)."""
    for folder, shapes, seed, shard_size in ((TRAIN_DATA, TRAIN_SHAPES, TRAIN_SEED, 128),
                                             (TEST_DATA, TEST_SHAPES, TEST_SEED, 64)):
        if (folder / "index.json").is_file():
            print(f"{folder} exists; kept")
            continue
        run_synth(folder, num=shapes, seed=seed, shard_size=shard_size, workers=2)
        print(f"{shapes} shapes of seed {seed} -> {folder}")


def ablation_plan(steps: int) -> dict[str, list[str]]:
    """The runs to train for a budget of `steps`: the ablations, plus the unchanged recipe
    when the budget is not the shipped model's."""
    plan = {} if steps == RECIPE_STEPS else {"reference": []}
    return plan | ABLATIONS


def train_ablations(args) -> None:
    """Train (or resume) every run of `ablation_plan(args.steps)` to `args.steps` steps."""
    for name, options in ablation_plan(args.steps).items():
        folder = ABLATION_RUNS / name
        last = folder / "checkpoints" / "last.ckpt"
        if last.is_file() and checkpoint_step(last) >= args.steps:
            print(f"{name}: trained ({args.steps} steps)")
            keep_log(name)
            continue
        command = [
            sys.executable, "-m", "rig_lightning", "fit", "--config", str(RECIPE),
            *recipe_as_shipped(), *options,
            f"--trainer.max_steps={args.steps}", "--trainer.max_time=null",
            "--trainer.enable_progress_bar=false", f"--trainer.default_root_dir={folder}",
            f"--trainer.logger.init_args.save_dir={ABLATION_RUNS}", f"--trainer.logger.init_args.name={name}",
        ] + (["--ckpt_path", "last"] if last.is_file() else [])
        print(f"{name}: training ({' '.join(options) or 'the recipe unchanged'}), log in {folder}.log")
        folder.parent.mkdir(parents=True, exist_ok=True)
        with open(f"{folder}.log", "a") as log:
            subprocess.run(command, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT, check=True)
        keep_log(name)


def keep_log(name: str) -> None:
    """Copy a run's CSV log and resolved config (its latest version) to results/ablations/<name>/."""
    latest = max((ABLATION_RUNS / name).glob("version_*"), key=lambda p: int(p.name.split("_")[1]))
    kept = ABLATION_LOGS / name
    kept.mkdir(parents=True, exist_ok=True)
    for file in ("metrics.csv", "config.yaml"):
        shutil.copyfile(latest / file, kept / file)
        relative_paths(kept / file)


def checkpoint_step(path: Path) -> int:
    """The optimizer steps a Lightning checkpoint has taken."""
    return int(read_checkpoint(path)["global_step"])


def logged_steps(log: Path) -> int:
    """The optimizer steps of a run, from its CSV log (CSVLogger's metrics.csv): the rows after
    step N are logged under N - 1 (0-based)."""
    with open(log, newline="") as f:
        return 1 + max(int(row["step"]) for row in csv.DictReader(f) if row.get("step"))


def relative_paths(file: Path) -> None:
    """Rewrite the repository's absolute paths in a kept text file as repository-relative ones, so
    that results/ holds no machine's folder names."""
    text = file.read_text()
    file.write_text(text.replace(f"{ROOT}/", "").replace(str(ROOT), "."))


def display_path(path: Path) -> str:
    """`path` relative to the repository when inside it (an editable install), else as is."""
    path = Path(path).resolve()
    return str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path)


def trained_models() -> dict[str, dict]:
    """name -> {"model": path, "steps": training steps} of the shipped model and every trained run."""
    shipped = shipped_model_dir()
    if shipped is None:
        raise SystemExit("no shipped model in rig_lightning/assets/model: export one first")
    models = {"shipped": {"model": shipped, "steps": logged_steps(SHIPPED_LOG / "metrics.csv")}}
    for name in ("reference", *ABLATIONS):
        last = ABLATION_RUNS / name / "checkpoints" / "last.ckpt"
        if last.is_file():
            models[name] = {"model": last, "steps": checkpoint_step(last)}
    return models


def evaluate_all(args) -> None:
    """Metrics of every trained model and of the baselines on the test split, and the galleries."""
    REPORT_DATA.mkdir(parents=True, exist_ok=True)
    models = trained_models()
    # the shipped model once more with seed EVAL_SEED + 1 (other points, other diffusion noise): how
    # far two evaluations of one model differ, the noise level of the comparisons
    runs = [(name, entry, EVAL_SEED) for name, entry in models.items()] + [
        (OTHER_SEED_RUN, models["shipped"], EVAL_SEED + 1)]
    for name, entry, seed in runs:
        out = REPORT_DATA / name
        evaluate(test_urls(), out, model=str(entry["model"]), seed=seed, gallery=0)
        report = json.loads((out / "metrics.json").read_text())
        report["settings"] |= {"model": display_path(entry["model"]), "steps": entry["steps"]}
        (out / "metrics.json").write_text(json.dumps(report, indent=2) + "\n")
        for file in ("metrics.json", "metrics.md"):
            relative_paths(out / file)
    shipped = load_model(shipped_model_dir())
    baselines = score_baselines(test_urls(), shipped.config.num_points, shipped.config.max_joints, EVAL_SEED)
    (REPORT_DATA / "baselines.json").write_text(json.dumps(baselines, indent=2) + "\n")
    draw_galleries(shipped)


def write_report(args) -> None:
    """docs/RESULTS.md and the training-curve figure, from results/report/ and results/shipped/."""
    metrics = {
        path.parent.name: json.loads(path.read_text()) for path in sorted(REPORT_DATA.glob("*/metrics.json"))
    }
    if "shipped" not in metrics:
        raise SystemExit(f"no {REPORT_DATA / 'shipped' / 'metrics.json'}: run the evaluate step first")
    baselines = json.loads((REPORT_DATA / "baselines.json").read_text())
    training_curves_png(SHIPPED_LOG / "metrics.csv", IMAGES / "results_training.png")
    DOC.write_text(results_markdown(metrics, baselines, test_summary(), RECIPE_STEPS))
    print(f"report -> {DOC}")


def test_summary() -> dict:
    """Shapes and categories of the test data set, from the shards' index."""
    index = json.loads((TEST_DATA / "index.json").read_text())
    return {"shapes": sum(split["num_samples"] for split in index["splits"].values()),
            "seed": TEST_SEED, "categories": list(CATEGORIES)}


# ---------------------------------------------------------------------------------------------
# Galleries


def first_of_each_category() -> list:
    """The first test asset of every category, in CATEGORIES order."""
    found = {}
    urls = resolve_datasets(test_urls(), "test")[0]
    for sample in tarfile_samples({"url": url} for url in urls):
        asset = decode_sample(sample)
        found.setdefault(asset.category, asset)
        if len(found) == len(CATEGORIES):
            break
    return [found[category] for category in CATEGORIES if category in found]


def skeleton_gallery(model, assets: list, config: ExampleConfig, titles: list[str], path: Path) -> None:
    """Generated (red) and GT (green) skeletons of `assets` made into examples with `config`."""
    examples = [make_example(asset, config, key_generator(EVAL_SEED, asset.key)) for asset in assets]
    batch = collate(examples, model.config.max_joints)
    with torch.inference_mode():
        predicted = model.generate(batch["points"], batch["normals"], max_joints=model.config.max_joints,
                                   generator=torch.Generator().manual_seed(EVAL_SEED))
    figure = skeleton_figure(
        [example.points for example in examples],
        [{"predicted": (p.joints.numpy(), p.parents.numpy()), "ground truth": (e.joints, e.parents)}
         for p, e in zip(predicted, examples)],
        titles=titles,
    )
    figure_to_png(figure, path, dpi=60)


def draw_galleries(model) -> None:
    """docs/images/results_gallery.png (every category) and results_posed.png (posed inputs)."""
    assets = first_of_each_category()
    plain = ExampleConfig(model.config.num_points, model.config.max_joints)
    skeleton_gallery(model, assets, plain, [a.category for a in assets], IMAGES / "results_gallery.png")
    posed = ExampleConfig(model.config.num_points, model.config.max_joints, pose_probability=1.0,
                          max_angle=POSE_ANGLE)
    chosen = assets[:POSED_SHAPES]
    skeleton_gallery(model, chosen, posed, [f"{a.category}, posed" for a in chosen], IMAGES / "results_posed.png")


# ---------------------------------------------------------------------------------------------


def run_all(args) -> None:
    for step in (make_data, train_ablations, evaluate_all, write_report):
        step(args)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    for name, step in (("data", make_data), ("ablations", train_ablations), ("evaluate", evaluate_all),
                       ("report", write_report), ("all", run_all)):
        command = commands.add_parser(name)
        command.set_defaults(step=step)
        if name in ("ablations", "all"):
            command.add_argument("--steps", type=int, default=ABLATION_STEPS,
                                 help=f"training steps of every ablation (default {ABLATION_STEPS}; "
                                      f"{RECIPE_STEPS}: the shipped run's)")
    args = parser.parse_args()
    args.step(args)


if __name__ == "__main__":
    main()
