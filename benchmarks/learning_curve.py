"""Learning curves on a CPU: how fast a config learns, measured by real generation.

    # one run: train for 30 minutes of training time, validate every 100 steps
    python benchmarks/learning_curve.py run --out results/curves/small.csv --minutes 30 \
        --every 100 -- --config configs/synthetic_small.yaml --data.train=data/synth ...
    # the same run validated again with other generation settings (kept checkpoints)
    python benchmarks/learning_curve.py run ... --keep-checkpoints runs/small_kept -- ...
    python benchmarks/learning_curve.py rescore runs/small_kept --curve results/curves/small.csv \
        --out results/curves/small_t0.5.csv -- <the run's arguments> --model.temperature=0.5
    # several runs on one plot (metrics against minutes and against samples seen)
    python benchmarks/learning_curve.py plot results/curves/*.csv --out docs/images/curves.png
    # a checkpoint to commit between stretches (optimizer moments in bfloat16), then resume it
    python benchmarks/learning_curve.py pack runs/x/checkpoints/last.ckpt --out results/x/resume.ckpt
    python benchmarks/learning_curve.py run --out results/curves/small.csv --minutes 60 \
        --every 100 --resume results/x/resume.ckpt -- <the run's arguments>
    # one run as a markdown table (every row, or every k-th and the last)
    python benchmarks/learning_curve.py table results/curves/small.csv [--every-row 2]

`run` builds the trainer exactly as `rig-lightning fit` does (everything after `--` is passed to
LightningCLI), then trains until the first validation after `--minutes` of training time (so
the run's last checkpoint holds all of it); validation runs every `--every` steps and its time
is not counted. `--resume CKPT` goes on from a checkpoint of the run, appending to the same
CSV. Validation is the trainer's own: teacher-forced losses on every validation shape, and real
generation (not teacher forcing) scored with the metrics on `generation_shapes` shapes (set it
to the size of the validation set to score all of them). `--steps N` stops after N steps
instead if that comes first (with no `--minutes`, only the steps end the run); the learning rate stays at its peak after warmup unless
`--anneal` decays it over those N steps (the recipe's cosine). Every validation appends a row
to the CSV: minutes of training, samples seen, step, the learning rate, the stretch (0, then
one more per resume), how busy the machine was (load, cpu_per_second), and every logged value
(val/cd_j2j, val/iou, val/joint_count_error, val/connectivity_accuracy, val/skin_points_avg_l1,
val/random_cd_j2j, the loss terms, the last train losses). A CSV written before validation's
skinning scores were named `val/skin_points_*` (they are on the sampled points, not the mesh
vertices `evaluate` scores) is read with its `val/skin_*` columns renamed, so `table` and `plot`
read both, and a resume rewrites it whole with today's names.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import time
from pathlib import Path

import lightning as L
import matplotlib
import torch
from lightning.pytorch.callbacks import ModelCheckpoint

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from rig_lightning.cli import cli_main  # noqa: E402
from rig_lightning.training import POINT_SKIN_NAMES  # noqa: E402

PLOTTED = (
    "val/cd_j2j",
    "val/iou",
    "val/joint_count_error",
    "val/connectivity_accuracy",
    "val/skin_points_avg_l1",
    "val/joint",
)
# a CSV's column under its old name -> today's (validation's skinning scores, named apart from evaluate's)
OLD_COLUMNS = {f"val/{old}": f"val/{new}" for old, new in POINT_SKIN_NAMES.items()}


class TrainingClock(L.Callback):
    """Counts training time (wall time minus validation), stops the fit at the first validation
    after `minutes` (or after `steps`, if given) and writes one CSV row per validation.

    A resumed curve passes the rows written so far: its clock goes on from their last minutes
    (so `minutes` is the whole curve's budget) and its rows carry the next `stretch` number.
    Every row also records how busy the machine was: the 1-minute load average and the CPU
    seconds the training process used since the last row, per wall second of training
    (about 2 on two idle cores; less when other work shares them)."""

    def __init__(self, minutes: float | None, steps: int | None, out: Path, rows: list[dict] | None = None):
        self.budget = math.inf if minutes is None else minutes * 60
        self.steps = steps
        self.out = out
        self.rows: list[dict] = list(rows or [])
        self.offset = self.rows[-1]["minutes"] * 60 if self.rows else 0.0
        self.stretch = int(self.rows[-1].get("stretch", 0)) + 1 if self.rows else 0
        self.started = self.paused = 0.0
        self.paused_total = 0.0
        self.cpu_mark = self.wall_mark = 0.0

    def training_seconds(self) -> float:
        return self.offset + time.perf_counter() - self.started - self.paused_total

    def on_train_start(self, trainer, pl_module) -> None:
        self.started = time.perf_counter()
        self.cpu_mark, self.wall_mark = time.process_time(), self.training_seconds()

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        if trainer.global_step == self.steps:
            trainer.should_stop = True

    def on_validation_start(self, trainer, pl_module) -> None:
        self.paused = time.perf_counter()

    def on_validation_end(self, trainer, pl_module) -> None:
        self.paused_total += time.perf_counter() - self.paused
        if trainer.sanity_checking:
            return
        batch_size = trainer.datamodule.batch_size * trainer.world_size
        seconds, cpu = self.training_seconds(), time.process_time()
        row = {
            "minutes": seconds / 60,
            "samples": trainer.global_step * batch_size,
            "step": trainer.global_step,
            "lr": trainer.optimizers[0].param_groups[0]["lr"],
            "stretch": self.stretch,
            "load": os.getloadavg()[0],
            "cpu_per_second": (cpu - self.cpu_mark) / max(seconds - self.wall_mark, 1e-9),
        }
        self.cpu_mark, self.wall_mark = cpu, seconds
        row.update({k: float(v) for k, v in sorted(trainer.callback_metrics.items())})
        self.rows.append(row)
        write_curve(self.rows, self.out)
        # the budget ends a run at a validation, just after its checkpoints: a resume loses nothing
        if seconds >= self.budget:
            trainer.should_stop = True


def write_curve(rows: list[dict], out: Path) -> None:
    """Write the rows (the last one's columns first) and print the last one."""
    last = rows[-1]
    names = sorted({key for r in rows for key in r}, key=lambda k: (k not in last, k))
    out.parent.mkdir(parents=True, exist_ok=True)
    with out.open("w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=names)
        writer.writeheader()
        writer.writerows(rows)
    print(
        f"[curve] {last['minutes']:.1f} min, {last['samples']:.0f} samples: "
        + ", ".join(f"{k}={last[k]:.4f}" for k in PLOTTED if k in last),
        flush=True,
    )


def run(
    out: Path,
    minutes: float | None,
    every: int,
    cli_args: list[str],
    steps: int | None = None,
    keep: Path | None = None,
    anneal: bool = False,
    resume: Path | None = None,
) -> None:
    """Train until `minutes` of training time (None: until `steps`); with `resume` (a checkpoint of this curve's run),
    go on from it, appending to the CSV `out` (whose last row gives the minutes so far)."""
    if anneal and steps is None:
        raise ValueError("anneal decays the learning rate over `steps`: give them")
    clock = TrainingClock(minutes, steps, out, read_curve(out) if resume is not None else None)
    # without a step limit the schedule's length is Lightning's 1,000-epoch default: the rate
    # stays at its peak after warmup; with anneal the recipe's cosine ends at the last step
    max_steps = steps if anneal else -1
    cli = cli_main(
        cli_args
        + [
            "--trainer.max_time=null",
            f"--trainer.max_steps={max_steps}",
            f"--trainer.val_check_interval={every}",
            "--trainer.check_val_every_n_epoch=null",
        ],
        run=False,
    )
    cli.trainer.callbacks.append(clock)
    if keep is not None:  # one checkpoint per validation, for `rescore`
        cli.trainer.callbacks.append(ModelCheckpoint(dirpath=keep, filename="{step}", save_top_k=-1))
    cli.trainer.fit(cli.model, datamodule=cli.datamodule, ckpt_path=resume)


def rescore(kept: Path, curve: Path, out: Path, cli_args: list[str]) -> None:
    """Validate every checkpoint of `run --keep-checkpoints` again under other generation
    settings (`--model.temperature=0.5`, `--model.network.sampling_steps=...`) and write the
    curve a run with those settings would have drawn: generation draws from its own seeded
    generator, so the run's weights would have been the same. Rows keep the run's minutes and
    samples (from its CSV); the teacher-forced losses draw new diffusion noise."""
    trained = {int(row["step"]): row for row in read_curve(curve)}
    cli = cli_main(cli_args + ["--trainer.logger=false"], run=False)
    rows = []
    steps = {int(path.stem.removeprefix("step=")): path for path in kept.glob("step=*.ckpt")}
    for step, path in sorted(steps.items()):
        # the state_dict holds the weights validation used (EMA weights when the run averaged)
        cli.model.load_state_dict(torch.load(path, map_location="cpu", weights_only=False)["state_dict"])
        cli.trainer.validate(cli.model, datamodule=cli.datamodule, verbose=False)
        row = {key: trained[step][key] for key in ("minutes", "samples", "step")}
        row.update({k: float(v) for k, v in sorted(cli.trainer.callback_metrics.items())})
        rows.append(row)
        write_curve(rows, out)


def pack(ckpt: Path, out: Path) -> None:
    """Write a checkpoint small enough to commit between stretches of a campaign: the
    optimizer's moments in bfloat16 (AdamW casts them back to its parameters' float32 when the
    checkpoint is loaded), the weights, EMA weights and everything else as they are."""
    checkpoint = torch.load(ckpt, map_location="cpu", weights_only=False)
    for optimizer in checkpoint.get("optimizer_states", []):
        for state in optimizer["state"].values():
            for key, value in state.items():
                if key != "step" and torch.is_tensor(value) and value.is_floating_point():
                    state[key] = value.to(torch.bfloat16)
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.save(checkpoint, out)
    print(
        f"packed {ckpt} ({ckpt.stat().st_size / 2**20:.1f} MB) -> {out} ({out.stat().st_size / 2**20:.1f} MB)"
    )


def read_curve(path: Path) -> list[dict[str, float]]:
    """The rows of a CSV written by `run` (empty cells left out), old column names read as
    today's (`OLD_COLUMNS`)."""
    with path.open() as file:
        return [
            {OLD_COLUMNS.get(k, k): float(v) for k, v in row.items() if v != ""}
            for row in csv.DictReader(file)
        ]


TABLE_COLUMNS = {
    "minutes": "{:.1f}",
    "samples": "{:.0f}",
    "val/cd_j2j": "{:.3f}",
    "val/iou": "{:.3f}",
    "val/joint_count_error": "{:.1f}",
    "val/connectivity_accuracy": "{:.3f}",
    "val/skin_points_avg_l1": "{:.3f}",
    "val/joint": "{:.3f}",
}


def trend(
    rows: list[dict[str, float]], count: int, names=("val/cd_j2j", "val/iou")
) -> dict[str, tuple[float, float]]:
    """Per metric, its mean over the `count` rows before the last `count`, and over the last
    `count`: whether a curve still improves at its end, beyond one row's noise."""
    if count < 1 or len(rows) < 2 * count:
        raise ValueError(
            f"a trend over {count} rows needs at least {2 * count} rows, the curve has {len(rows)}"
        )
    before, last = rows[-2 * count : -count], rows[-count:]
    return {
        name: (sum(r[name] for r in before) / count, sum(r[name] for r in last) / count) for name in names
    }


def table(path: Path, every_row: int, trend_rows: int = 0) -> None:
    """Print one run as a markdown table: every `every_row`-th validation and the last; with
    `trend_rows`, the means of the last rows against those before them."""
    rows = read_curve(path)
    shown = [r for i, r in enumerate(rows) if (i + 1) % every_row == 0 or i == len(rows) - 1]
    print("| " + " | ".join(name.removeprefix("val/") for name in TABLE_COLUMNS) + " |")
    print("|" + "---|" * len(TABLE_COLUMNS))
    for row in shown:
        print(
            "| "
            + " | ".join(fmt.format(row[name]) if name in row else "" for name, fmt in TABLE_COLUMNS.items())
            + " |"
        )
    if rows and "val/random_cd_j2j" in rows[-1]:
        print(f"\nrandom surface points: CD-J2J {rows[-1]['val/random_cd_j2j']:.3f}")
    if trend_rows:
        means = trend(rows, trend_rows)
        print(
            f"\nmean of the last {trend_rows} rows against the {trend_rows} before them: "
            + ", ".join(
                f"{name.removeprefix('val/')} {before:.4f} -> {last:.4f}"
                for name, (before, last) in means.items()
            )
        )


def plot(curves: list[Path], out: Path) -> None:
    runs = {path.stem: read_curve(path) for path in curves}
    fig, axes = plt.subplots(2, len(PLOTTED), figsize=(3.2 * len(PLOTTED), 6), squeeze=False)
    for row, x in enumerate(("minutes", "samples")):
        for col, name in enumerate(PLOTTED):
            ax = axes[row, col]
            for label, rows in runs.items():
                points = [(r[x], r[name]) for r in rows if name in r]
                if points:
                    ax.plot(*zip(*points), marker=".", label=label)
            if name == "val/cd_j2j":
                baseline = [
                    r["val/random_cd_j2j"] for rows in runs.values() for r in rows if "val/random_cd_j2j" in r
                ]
                if baseline:
                    ax.axhline(sum(baseline) / len(baseline), color="gray", ls="--", label="random joints")
            ax.set_title(name.removeprefix("val/"), fontsize=9)
            ax.set_xlabel("training minutes" if x == "minutes" else "samples seen", fontsize=8)
            ax.tick_params(labelsize=7)
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=90)
    print(f"wrote {out}")


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    cli_args: list[str] = []
    if "--" in argv:
        cut = argv.index("--")
        argv, cli_args = argv[:cut], argv[cut + 1 :]
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    run_parser = commands.add_parser("run", help="train one config and record its curve")
    run_parser.add_argument("--out", type=Path, required=True, help="CSV to write")
    run_parser.add_argument(
        "--minutes", type=float, help="training time budget (needed unless --steps ends the run)"
    )
    run_parser.add_argument(
        "--steps",
        type=int,
        help="stop after this many steps if that comes first: a slower machine "
        "then trains exactly the steps of another's minutes (runs are "
        "deterministic by step; the rate stays at its peak unless --anneal)",
    )
    run_parser.add_argument(
        "--anneal",
        action="store_true",
        help="decay the learning rate over --steps (the recipe's cosine) "
        "instead of keeping its peak to the end",
    )
    run_parser.add_argument("--every", type=int, default=100, help="validate every N steps")
    run_parser.add_argument(
        "--resume",
        type=Path,
        metavar="CKPT",
        help="go on from this checkpoint of the run, appending to --out "
        "(--minutes is then the whole curve's budget)",
    )
    run_parser.add_argument(
        "--keep-checkpoints",
        type=Path,
        metavar="DIR",
        help="save a checkpoint at every validation (step=N.ckpt) for rescore",
    )
    rescore_parser = commands.add_parser("rescore", help="validate a run's kept checkpoints again")
    rescore_parser.add_argument("kept", type=Path, help="the run's --keep-checkpoints folder")
    rescore_parser.add_argument("--curve", type=Path, required=True, help="the run's CSV")
    rescore_parser.add_argument("--out", type=Path, required=True, help="CSV to write")
    pack_parser = commands.add_parser("pack", help="a checkpoint small enough to commit (bf16 moments)")
    pack_parser.add_argument("ckpt", type=Path)
    pack_parser.add_argument("--out", type=Path, required=True, help="checkpoint to write")
    plot_parser = commands.add_parser("plot", help="draw several curves on one figure")
    plot_parser.add_argument("curves", type=Path, nargs="+")
    plot_parser.add_argument("--out", type=Path, required=True, help="PNG to write")
    table_parser = commands.add_parser("table", help="print one curve as a markdown table")
    table_parser.add_argument("curve", type=Path)
    table_parser.add_argument("--every-row", type=int, default=1, help="show every k-th row")
    table_parser.add_argument(
        "--trend",
        type=int,
        default=0,
        metavar="K",
        help="also print the mean CD-J2J and IoU of the last K rows against the K before",
    )
    args = parser.parse_args(argv)
    if args.command == "run" and args.minutes is None and args.steps is None:
        parser.error("run needs --minutes, --steps or both")
    if args.command == "run":
        run(
            args.out,
            args.minutes,
            args.every,
            cli_args,
            args.steps,
            args.keep_checkpoints,
            args.anneal,
            args.resume,
        )
    elif args.command == "rescore":
        rescore(args.kept, args.curve, args.out, cli_args)
    elif args.command == "pack":
        pack(args.ckpt, args.out)
    elif args.command == "plot":
        plot(args.curves, args.out)
    else:
        table(args.curve, args.every_row, args.trend)


if __name__ == "__main__":
    main()
