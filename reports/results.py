"""Rebuild the results report (docs/RESULTS.md and docs/images/results_real_gallery.png).

    python reports/results.py all [--model DIR|X.ckpt] [--blender-python PY] [--limit N]
    python reports/results.py data       # the synthetic test set (200 shapes of seed 99), once
    python reports/results.py evaluate   # the model and the baselines by category -> results/report/scores.json
    python reports/results.py report     # docs/RESULTS.md and the gallery, from scores.json

Two test sets, each scored by category:

- synthetic: `rig-data synth --num 200 --seed 99`, all three of its splits (no training run uses
  seed 99, and an asset is drawn from the generator seeded by (seed, index), so none of these
  shapes is a training shape);
- real: the test split of `data/real` (`rig-data packages`: split by source package, so no test
  asset's package is trained on), its categories from each sample's meta.json.

`evaluate` splits each set into one shard per category (`categories.py`), runs
`rig-lightning evaluate` on each with the model's generation settings and the best of
`RIG_SAMPLES` skeletons as `rig` keeps (unless the model's generation settings name a count),
scores the baselines (`baselines.py`; bone heat through `--blender-python`, an interpreter with
bpy, by default this one if it has bpy) on the same shards, and writes everything, with the
commit, model, data and date, to results/report/scores.json. `--limit N` scores only the first N
shapes of each category (a quick check; the report says so). `report` writes docs/RESULTS.md
(`results_markdown.py`) and draws the gallery: `GALLERY_SHAPES` real test meshes, rigged by the
model as `rig` rigs them (`rig_lightning.rig_mesh`), beside their ground truth.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import hashlib
import importlib.util
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from datetime import datetime, timezone
from pathlib import Path

import torch
from ablations import SCORES as ABLATION_SCORES
from ablations import ablation_section
from baselines import score_baselines
from categories import pooled, split_by_category
from results_markdown import results_markdown

from rig_lightning import load_model, rig_mesh
from rig_lightning.data import DataError, resolve_datasets
from rig_lightning.evaluate import evaluate
from rig_lightning.io.shards import decode_sample
from rig_lightning.model_files import generation_of, resolve_model_path
from rig_lightning.viz import figure_to_png, skeleton_figure

ROOT = Path(__file__).resolve().parent.parent
SYNTHETIC = ROOT / "data" / "synthetic_test"
SYNTHETIC_SHAPES, SYNTHETIC_SEED = 200, 99
REAL = ROOT / "data" / "real"
CURVE = ROOT / "results" / "campaign" / "small.csv"
SCORES = ROOT / "results" / "report" / "scores.json"
DOC = ROOT / "docs" / "RESULTS.md"
GALLERY = ROOT / "docs" / "images" / "results_real_gallery.png"
RIG_SAMPLES = 4  # skeletons per shape, the best kept: `rig`'s count where the model names none
EVAL_SEED = 0
GALLERY_SHAPES = 8
GALLERY_VERTICES = 3000  # mesh vertices drawn per view (evenly strided)


def test_sets(args) -> dict[str, str]:
    """name -> shards of each test set: every split of the synthetic one, the real one's test split."""
    return {"synthetic": str(Path(args.synthetic) / "*.tar"), "real": str(Path(args.real))}


# ---------------------------------------------------------------------------------------------
# Steps


def make_data(args) -> None:
    """The synthetic test set, written once (delete the folder to draw it again); the real one is
    `rig-data packages`' to build."""
    from data_tools.synth.generate import run_synth

    folder = Path(args.synthetic)
    if (folder / "index.json").is_file():
        print(f"{folder} exists; kept")
    else:
        run_synth(folder, num=SYNTHETIC_SHAPES, seed=SYNTHETIC_SEED, shard_size=256, workers=1)
        print(f"{SYNTHETIC_SHAPES} shapes of seed {SYNTHETIC_SEED} -> {folder}")
    if not (Path(args.real) / "index.json").is_file():
        print(f"{args.real}: no real test set (build it with `rig-data packages --out {args.real}`)")


def evaluate_all(args) -> None:
    """Every test set by category: the model and the baselines -> `args.scores`."""
    started = time.time()
    model_path = resolve_model_path(args.model)
    network = load_model(str(model_path))
    samples = generation_of(network).num_samples or RIG_SAMPLES
    blender = args.blender_python or (sys.executable if importlib.util.find_spec("bpy") else None)
    sets = {}
    with tempfile.TemporaryDirectory(prefix="report_") as folder:
        for name, spec in test_sets(args).items():
            if not _exists(spec):
                print(f"{name}: no shards at {spec}; left out of the report")
                continue
            split = split_by_category(resolve_datasets(spec, "test")[0], Path(folder) / name, args.limit)
            sets[name] = {"data": display_path(spec), "unreadable": split["unreadable"], "categories": {}}
            for category, entry in split["categories"].items():
                print(f"{name} / {category}: {entry['shapes']} shapes")
                out = Path(folder) / name / category
                try:
                    evaluate(
                        entry["shards"],
                        out,
                        model=str(model_path),
                        samples=samples,
                        seed=EVAL_SEED,
                        gallery=0,
                    )
                    report = json.loads((out / "metrics.json").read_text())
                    methods = {"model": {k: v for k, v in report.items() if k not in ("settings", "skipped")}}
                    methods |= score_baselines(
                        entry["shards"],
                        network.config.num_points,
                        network.config.max_joints,
                        EVAL_SEED,
                        blender,
                    )
                except (DataError, ValueError) as error:  # one category's bad data: reported, the rest go on
                    sets[name]["unreadable"].append(f"{category}: not scored ({error})")
                    continue
                sets[name]["categories"][category] = {
                    "shapes": entry["shapes"],
                    "skin_shapes": entry["skin_shapes"],
                    "packages": entry["packages"],
                    "skipped": report["skipped"],
                    "methods": methods,
                }
                sets[name]["settings"] = {
                    k: v for k, v in report["settings"].items() if k not in ("model", "data")
                }
            if not sets[name]["categories"]:
                print(
                    f"{name}: no category could be scored; left out of the report:",
                    *sets.pop(name)["unreadable"],
                )
                continue
            sets[name]["all"] = pool(sets[name]["categories"])
    scores = {
        "provenance": provenance(args, model_path, network, blender, time.time() - started),
        "sets": sets,
    }
    Path(args.scores).parent.mkdir(parents=True, exist_ok=True)
    Path(args.scores).write_text(json.dumps(scores, indent=2) + "\n")
    print(f"scores -> {args.scores}")


def pool(categories: dict) -> dict:
    """The whole set's row of every method (`categories.pooled`), and bone heat's failures."""
    entries = list(categories.values())
    methods = {name for entry in entries for name in entry["methods"]}
    skin = [entry["skin_shapes"] for entry in entries]
    out = {
        name: pooled([entry["methods"].get(name, {}) for entry in entries], skin) for name in sorted(methods)
    }
    heat = [entry["methods"].get("bone_heat", {}) for entry in entries]
    out["bone_heat"]["failed"] = [message for row in heat for message in row.get("failed", [])]
    reasons = {row["not_measured"] for row in heat if "not_measured" in row}
    if reasons:
        out["bone_heat"]["not_measured"] = "; ".join(sorted(reasons))
    return {"shapes": sum(e["shapes"] for e in entries), "skin_shapes": sum(skin), "methods": out}


def read_curve(path: Path) -> list[dict[str, float]]:
    """The rows of a `benchmarks/learning_curve.py` CSV as floats (empty cells left out)."""
    with path.open(newline="") as file:
        return [{k: float(v) for k, v in row.items() if v != ""} for row in csv.DictReader(file)]


def write_report(args) -> None:
    """docs/RESULTS.md and the gallery of real meshes, from `args.scores`."""
    path = Path(args.scores)
    if not path.is_file():
        raise SystemExit(f"no {path}: run `python reports/results.py evaluate` first")
    scores = json.loads(path.read_text())
    gallery = Path(args.gallery)
    shown = (
        draw_gallery(scores["provenance"]["model"]["path"], Path(args.real), gallery)
        if _exists(args.real)
        else []
    )
    doc = Path(args.doc)
    curve = read_curve(Path(args.curve)) if Path(args.curve).is_file() else None
    ablations = Path(args.ablations)
    extra = ablation_section(json.loads(ablations.read_text())) if ablations.is_file() else []
    doc.write_text(
        results_markdown(scores, os.path.relpath(gallery, doc.parent) if shown else None, shown, curve, extra)
    )
    print(f"report -> {doc}")


# ---------------------------------------------------------------------------------------------
# Provenance and the gallery


def provenance(args, model_path: Path, network, blender: str | None, seconds: float) -> dict:
    """What the scores come from: commit, model, data, machine, date and command."""
    weights = model_path / "model.safetensors" if model_path.is_dir() else model_path
    return {
        "commit": git_commit(),
        "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "command": " ".join(["python reports/results.py", *args.argv]),
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}, "
        f"load average {os.getloadavg()[0]:.1f} at the end",
        "seconds": round(seconds),
        "limit": args.limit,
        "model": {
            "path": display_path(model_path),
            "sha256": sha256(weights)[:16],
            "config": dataclasses.asdict(network.config),
            "generation": dataclasses.asdict(generation_of(network)),
        },
        "data": {name: data_summary(spec) for name, spec in test_sets(args).items() if _exists(spec)},
        "bone_heat": blender and _bpy_version(blender),
    }


def data_summary(spec: str) -> dict:
    """The shards of a test set, with their index's (and a package set's manifest's) checksum."""
    folder = Path(spec.removesuffix("*.tar"))
    summary = {"shards": [display_path(url) for url in resolve_datasets(spec, "test")[0]]}
    for name in ("index.json", "manifest.json"):
        if (folder / name).is_file():
            summary[f"{name} sha256"] = sha256(folder / name)[:16]
    return summary


def draw_gallery(model: str, real: Path, path: Path) -> list[str]:
    """Rig the first `GALLERY_SHAPES` real test meshes (taking the categories in turn) with the
    model, as `rig` does, and draw each beside its ground truth; returns their titles."""
    from webdataset.tariterators import tarfile_samples

    network = load_model(str(ROOT / model) if not Path(model).is_absolute() else model)
    assets = [
        decode_sample(s) for s in tarfile_samples({"url": u} for u in resolve_datasets(str(real), "test")[0])
    ]
    by_category: dict[str, list] = {}
    for asset in assets:
        by_category.setdefault(asset.category, []).append(asset)
    chosen = []
    while len(chosen) < min(GALLERY_SHAPES, len(assets)):
        for group in by_category.values():
            if group and len(chosen) < GALLERY_SHAPES:
                chosen.append(group.pop(0))
    clouds, skeletons, titles = [], [], []
    with torch.inference_mode():
        for asset in chosen:
            rig = rig_mesh(asset.vertices, asset.faces, model=network, seed=EVAL_SEED)
            clouds.append(asset.vertices[:: max(1, len(asset.vertices) // GALLERY_VERTICES)])
            skeletons.append(
                {"model": (rig.joints, rig.parents), "ground truth": (asset.rig.joints, asset.rig.parents)}
            )
            titles.append(
                f"{asset.category}: {Path(asset.source).stem} ({len(rig.joints)} / {asset.rig.num_joints} joints)"
            )
    path.parent.mkdir(parents=True, exist_ok=True)
    figure_to_png(skeleton_figure(clouds, skeletons, titles=titles), path, dpi=60)
    return titles


def git_commit() -> str:
    """HEAD's short hash, marked when the working tree has uncommitted changes."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"
    return f"{head} (with uncommitted changes)" if dirty else head


def _bpy_version(python: str) -> str:
    done = subprocess.run(
        [python, "-c", "import bpy, os, sys; print(bpy.app.version_string); sys.stdout.flush(); os._exit(0)"],
        capture_output=True,
        text=True,
        check=False,
    )
    return (
        f"bpy {done.stdout.strip().splitlines()[-1]}"
        if done.returncode == 0 and done.stdout.strip()
        else "bpy ?"
    )


def sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def display_path(path) -> str:
    """`path` relative to the repository when inside it, else as given."""
    resolved = Path(path).resolve()
    return str(resolved.relative_to(ROOT)) if resolved.is_relative_to(ROOT) else str(path)


def _exists(spec: str) -> bool:
    try:
        return bool(resolve_datasets(spec, "test")[0])
    except (FileNotFoundError, ValueError):
        return False


# ---------------------------------------------------------------------------------------------


def run_all(args) -> None:
    for step in (make_data, evaluate_all, write_report):
        step(args)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    for name, step in (
        ("data", make_data),
        ("evaluate", evaluate_all),
        ("report", write_report),
        ("all", run_all),
    ):
        command = commands.add_parser(name)
        command.set_defaults(step=step)
        command.add_argument("--synthetic", default=str(SYNTHETIC), help="the synthetic test set's folder")
        command.add_argument("--real", default=str(REAL), help="the real test set's folder (its test split)")
        command.add_argument(
            "--scores", default=str(SCORES), help="the scores file evaluate writes, report reads"
        )
        command.add_argument("--doc", default=str(DOC), help="the report written")
        command.add_argument(
            "--curve", default=str(CURVE), help="the shipped model's validation curve (learning_curve.py CSV)"
        )
        command.add_argument("--gallery", default=str(GALLERY), help="the gallery picture drawn")
        command.add_argument(
            "--ablations",
            default=str(ABLATION_SCORES),
            help="the ablations' scores (reports/ablations.py evaluate), a section of the report if present",
        )
        command.add_argument(
            "--model", default=None, help="an exported model folder or a .ckpt (default: shipped)"
        )
        command.add_argument(
            "--blender-python",
            default=None,
            help="an interpreter with bpy, for the bone-heat baseline (default: this one, if it has bpy)",
        )
        command.add_argument(
            "--limit", type=int, default=None, help="score only the first N shapes of each category"
        )
    args = parser.parse_args(argv)
    args.argv = sys.argv[1:] if argv is None else argv  # the command line the provenance records
    args.step(args)


if __name__ == "__main__":
    main()
