"""How many joints a model's candidate skeletons have, shape by shape, against the ground truth.

    python studies/joint_count_spread.py [--model shipped|DIR|X.ckpt] [--data data/real]
                                         [--split test] [--samples N] [--seed 0] [--out FILE]

Every shape of the split gets the candidates `rig` draws (the model's generation settings:
skeletons per shape, temperature, pointer temperature; batches of 8 in the stream's order, each
with a generator seeded `seed` + its index, as `evaluate` seeds them) and one line: its ground
truth's joint count, each candidate's count and score (the mean log-probability `rig` keeps the
best by), and the count of the kept one. The summary says how far apart a shape's candidates are
and how often the kept one is the candidate nearest the ground truth's count: a model that knows
how many joints a shape has draws candidates of about one count; one that does not, counts
spread over the whole range, and then no choice among them by score fixes the count.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

from rig_lightning.data import EvalStream, ExampleConfig, resolve_datasets
from rig_lightning.inference import RigOptions
from rig_lightning.model_files import generation_of, load_model, resolve_model_path
from rig_lightning.training import unpad


def candidate_counts(model, data: str, split: str, samples: int | None, seed: int) -> list[dict]:
    """Per shape: key, GT joint count, the candidates' (count, score), the kept index."""
    generation = generation_of(model).overridden(None, None, samples, RigOptions.samples)
    config = ExampleConfig(model.config.num_points, model.config.max_joints)
    rows = []
    with torch.inference_mode():
        for index, batch in enumerate(EvalStream(split, resolve_datasets(data, split), config, 8, seed)):
            groups = model.generate(
                batch["points"],
                batch["normals"],
                temperature=generation.temperature,
                pointer_temperature=generation.pointer_temperature,
                num_samples=generation.num_samples,
                generator=torch.Generator().manual_seed(seed + index),
                return_all=True,
            )
            for b, group in enumerate(groups):
                candidates = [(len(s.joints), s.score) for s in group]
                kept = max(range(len(group)), key=lambda i: group[i].score)  # as generate keeps
                gt = len(unpad(batch, b)[0])
                rows.append({"key": batch["__key__"][b], "gt": gt, "candidates": candidates, "kept": kept})
    return rows


def summary(rows: list[dict]) -> dict[str, float]:
    """Mean GT and kept counts, mean spread (max - min) of a shape's candidate counts, the share
    of shapes whose kept candidate is one nearest the GT count, and the mean |count - GT| of the
    kept and of the nearest candidate."""
    n = len(rows)
    kept = [r["candidates"][r["kept"]][0] for r in rows]
    nearest = [min(abs(c - r["gt"]) for c, _ in r["candidates"]) for r in rows]
    return {
        "shapes": n,
        "gt_joints": sum(r["gt"] for r in rows) / n,
        "kept_joints": sum(kept) / n,
        "spread": sum(max(c for c, _ in r["candidates"]) - min(c for c, _ in r["candidates"]) for r in rows)
        / n,
        "kept_is_nearest": sum(abs(k - r["gt"]) == d for k, r, d in zip(kept, rows, nearest)) / n,
        "kept_count_error": sum(abs(k - r["gt"]) for k, r in zip(kept, rows)) / n,
        "nearest_count_error": sum(nearest) / n,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="shipped", help="shipped, a model folder or a .ckpt")
    parser.add_argument("--data", default="data/real", help="a shard folder (its --split shards) or a glob")
    parser.add_argument("--split", default="test")
    parser.add_argument("--samples", type=int, help="candidates per shape (default: the model's)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, help="also write the lines to this file")
    args = parser.parse_args()
    model = load_model(resolve_model_path(None if args.model == "shipped" else args.model))
    rows = candidate_counts(model, args.data, args.split, args.samples, args.seed)
    lines = [f"model {args.model}, data {args.data} ({args.split}), seed {args.seed}"]
    lines += ["| shape | GT joints | candidates: joints (score) | kept |", "|---|---|---|---|"]
    for r in rows:
        cells = ", ".join(f"{c} ({s:.2f})" for c, s in r["candidates"])
        lines.append(f"| {r['key']} | {r['gt']} | {cells} | {r['candidates'][r['kept']][0]} |")
    lines.append("")
    lines += [f"{k}: {v:.3f}" if isinstance(v, float) else f"{k}: {v}" for k, v in summary(rows).items()]
    text = "\n".join(lines) + "\n"
    sys.stdout.write(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)


if __name__ == "__main__":
    main()
