"""The paper's ablations (DOI 10.1145/3731149) at one shared budget, for the results report.

    python reports/ablations.py train [--steps 2000]  # four runs from scratch (resumes a stopped one)
    python reports/ablations.py evaluate              # each on the synthetic test set and its posed copy

`train` trains the shipped model's recipe (configs/campaign.yaml: the `small` network on the
creatures of seed 1) unchanged and with one change each (`ABLATIONS`), every run for the same
number of steps with the recipe's cosine decay over them (`benchmarks/learning_curve.py run
--steps N --anneal`), so the four differ by their change alone (runs are deterministic by step).
Runs go to runs/ablations/<name>/ (not in git); each one's validation curve is
results/ablations/<name>.csv. `evaluate` exports each run's last checkpoint (EMA weights) and
scores it with `rig-lightning evaluate` (the run's generation settings, best of 4 as `rig`
keeps) on the synthetic test set (200 shapes of seed 99) and on its posed copy (`rig-data pose
data/synthetic_test --out data/synthetic_test_posed --seed 0 --max-angle 45`): the posed shapes
are what pose augmentation is for (a run's evaluation newer than its checkpoint is kept, so
`evaluate` can follow each run as it finishes). Scores go to results/ablations/scores.json, which
`reports/results.py report` renders as the report's ablation section (`ablation_section`).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
from datetime import datetime, timezone
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RUNS = ROOT / "runs" / "ablations"
LOGS = ROOT / "results" / "ablations"  # curves and scores, kept in git
SCORES = LOGS / "scores.json"
STEPS = 2000  # each run's budget: 32,000 training shapes at batch 16
EVERY = 500  # validate every N steps (the curve's rows)
RECIPE = ["--config", "configs/campaign.yaml", "--model.generation_shapes=64", "--data.cache_mb=3072"]
ABLATIONS = {  # name -> (what it changes, the recipe's options that change it)
    "reference": ("none: the recipe", []),
    "l2_head": ("an L2 regression head for the next joint", ["--model.network.joint_head=l2"]),
    "no_normals": ("points without their normals", ["--model.network.use_normals=false"]),
    "no_pose_augmentation": ("no online pose augmentation", ["--data.pose_probability=0"]),
}
TEST_SETS = {  # name -> shards: the report's synthetic test set, and the same shapes posed
    "synthetic": ROOT / "data" / "synthetic_test",
    "posed": ROOT / "data" / "synthetic_test_posed",
}
SHOWN = [  # (metric of metrics.json, column, higher is better)
    ("iou", "IoU", True),
    ("cd_j2j", "CD-J2J", False),
    ("cd_b2b", "CD-B2B", False),
    ("connectivity_accuracy", "connectivity (GT joints)", True),
    ("skin_avg_l1", "skin avg L1 (GT skeleton)", False),
]


def train_command(name: str, steps: int, every: int) -> list[str]:
    """The learning_curve.py line that trains (or resumes) ablation `name` for `steps` steps."""
    folder = RUNS / name
    command = [sys.executable, str(ROOT / "benchmarks" / "learning_curve.py"), "run"]
    command += ["--out", str(LOGS / f"{name}.csv"), "--steps", str(steps)]
    command += ["--anneal", "--every", str(every)]
    last = folder / "checkpoints" / "last.ckpt"
    if last.is_file():
        command += ["--resume", str(last)]
    command += ["--", *RECIPE, *ABLATIONS[name][1], "--trainer.enable_progress_bar=false"]
    command += [f"--trainer.default_root_dir={folder}", f"--trainer.logger.init_args.save_dir={RUNS}"]
    return command + [f"--trainer.logger.init_args.name={name}"]


def trained_steps(curve: Path) -> int:
    """The last step of a learning_curve.py CSV (0 when there is none)."""
    if not curve.is_file():
        return 0
    with curve.open(newline="") as file:
        return max((int(float(row["step"])) for row in csv.DictReader(file)), default=0)


def train(args) -> None:
    """Train every run of `ABLATIONS` to `args.steps` steps, skipping those already there."""
    LOGS.mkdir(parents=True, exist_ok=True)
    for name in args.only or ABLATIONS:
        done = trained_steps(LOGS / f"{name}.csv")
        if done >= args.steps:
            print(f"{name}: {done} steps trained; kept")
            continue
        print(f"{name}: training to step {args.steps}", flush=True)
        subprocess.run(train_command(name, args.steps, args.every), cwd=ROOT, check=True)


def evaluate_runs(args) -> None:
    """Export each trained run and score it on every test set -> `args.scores`. A run's scores
    newer than its last checkpoint are kept (runs are scored as they finish training)."""
    from rig_lightning.evaluate import evaluate
    from rig_lightning.export import export

    scores = {"steps": args.steps, "runs": {}}
    for name in ABLATIONS:
        ckpt = RUNS / name / "checkpoints" / "last.ckpt"
        if trained_steps(LOGS / f"{name}.csv") < args.steps or not ckpt.is_file():
            print(f"{name}: not trained to step {args.steps}; left out (run `train` first)")
            continue
        model = RUNS / name / "model"
        for set_name, folder in TEST_SETS.items():
            if not (folder / "index.json").is_file():
                print(f"{set_name}: no shards at {folder}; left out")
                continue
            out = RUNS / name / f"evaluate_{set_name}"
            if not is_newer(out / "metrics.json", ckpt):
                if not is_newer(model / "model.safetensors", ckpt):
                    export(ckpt, model, overwrite=True)
                evaluate(str(folder / "*.tar"), out, model=str(model), seed=0, gallery=0)
            report = json.loads((out / "metrics.json").read_text())
            scores["runs"].setdefault(name, {})[set_name] = {
                k: v for k, v in report.items() if k != "skipped"
            }
            print(f"{name} / {set_name}: IoU {report['iou']:.3f}, CD-J2J {report['cd_j2j']:.4f}", flush=True)
    scores["provenance"] = {
        "commit": subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
        ).stdout.strip(),
        "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f} at the end",
    }
    Path(args.scores).write_text(json.dumps(scores, indent=2) + "\n")
    print(f"scores -> {args.scores}")


def is_newer(path: Path, than: Path) -> bool:
    return path.is_file() and path.stat().st_mtime > than.stat().st_mtime


def ablation_section(scores: dict) -> list[str]:
    """The report's ablation section (markdown lines) from `evaluate_runs`' scores."""
    runs = scores["runs"]
    sets = [name for name in TEST_SETS if any(name in run for run in runs.values())]
    source = scores["provenance"]
    lines = [
        "## Ablations",
        "",
        f"The paper's ablations at one shared budget: the shipped model's recipe (configs/campaign.yaml) unchanged "
        f"and with one change each, every run {scores['steps']:,} steps from scratch (batch 16, the rate's cosine "
        "over those steps), scored by `rig-lightning evaluate` as above on the synthetic test set and on its posed "
        "copy (`rig-data pose`, joints turned up to 45 degrees: what pose augmentation is for). Trained and scored "
        f"by `python reports/ablations.py train` and `evaluate` (commit {source['commit']}, {source['date']}); "
        "their curves (training minutes, the machine's load) are results/ablations/<run>.csv. Best of each column "
        "in bold.",
        "",
    ]
    header = ["run", "change", *(f"{name}: {column}" for name in sets for _, column, _ in SHOWN)]
    best = {
        (set_name, key): (max if higher else min)(
            (run[set_name][key] for run in runs.values() if run.get(set_name, {}).get(key) is not None),
            default=None,
        )
        for set_name in sets
        for key, _, higher in SHOWN
    }
    rows = []
    for name, run in runs.items():
        cells = [name, ABLATIONS[name][0]]
        for set_name in sets:
            for key, _, _ in SHOWN:
                value = run.get(set_name, {}).get(key)
                text = "-" if value is None else f"{value:.3f}" if key != "cd_j2j" else f"{value:.4f}"
                cells.append(f"**{text}**" if value is not None and value == best[(set_name, key)] else text)
        rows.append(cells)
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(row) + " |" for row in rows] + [""]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    for name, step in (("train", train), ("evaluate", evaluate_runs)):
        command = commands.add_parser(name)
        command.set_defaults(step=step)
        command.add_argument("--steps", type=int, default=STEPS, help=f"every run's budget (default {STEPS})")
        if name == "train":
            command.add_argument("--every", type=int, default=EVERY, help="validate every N steps")
            command.add_argument("--only", nargs="+", choices=list(ABLATIONS), help="train only these runs")
        else:
            command.add_argument("--scores", default=str(SCORES), help="the scores file written")
    args = parser.parse_args(argv)
    args.step(args)


if __name__ == "__main__":
    main()
