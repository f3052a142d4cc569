"""Skeleton quality and joint-head time against the number of diffusion sampling steps.

    python studies/sampling_steps.py [--model shipped|DIR|X.ckpt] [--data "data/synthetic_test/*.tar"]
                                     [--steps 50 25 20 10] [--samples N] [--temperature T]
                                     [--pointer-temperature T] [--seed 0]

`sampling_steps` only sets how many respaced steps the ancestral sampler takes (the weights
were trained on all 1000 timesteps), so one trained model can be sampled with each count. The
skeletons are sampled as `rig` samples them: the model's generation settings (skeletons per
shape, temperature, pointer temperature; docs/downstream.md) unless an option overrides one. For
every count, the skeletons of every shape of `--data` (all splits of a test set made by
`reports/results.py data`) are generated from the same points and the same seeds, and scored
with the skeleton metrics of docs/metrics.md as `rig-lightning evaluate` scores them; the joint head's
time per generated joint is measured in the same run. The joint head is most of `rig`'s
generation time (docs/downstream.md), so this is the trade to choose `sampling_steps` from.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path

import torch

from rig_lightning.data import EvalStream, ExampleConfig, resolve_datasets
from rig_lightning.evaluate import EvalOptions, Evaluation
from rig_lightning.inference import RigOptions
from rig_lightning.model import RigAnything
from rig_lightning.model_files import GenerationSettings, generation_of, load_model, resolve_model_path

sys.path.insert(
    0, str(Path(__file__).resolve().parents[1] / "benchmarks")
)  # the machine line of the speed benchmarks
from harness import load_average, machine  # noqa: E402

SHOWN = ("iou", "precision", "recall", "cd_j2j", "cd_b2b")


def with_sampling_steps(model: RigAnything, steps: int) -> RigAnything:
    """The same weights with `steps` sampling steps (the schedule holds no weights)."""
    resampled = RigAnything(replace(model.config, sampling_steps=steps))
    resampled.load_state_dict(model.state_dict())
    return resampled.eval()


def score(model: RigAnything, data: str, generation: GenerationSettings, seed: int) -> dict[str, float]:
    """Skeleton metrics, mean generated joints, and joint-head milliseconds per generated joint."""
    config = ExampleConfig(model.config.num_points, model.config.max_joints)
    stream = EvalStream("test", resolve_datasets(data, "test"), config, 8, seed)
    options = EvalOptions(
        samples=generation.num_samples,
        seed=seed,
        temperature=generation.temperature,
        pointer_temperature=generation.pointer_temperature,
    )
    evaluation = Evaluation(model, options)
    head, head_seconds, head_calls = model.joint_head, [0.0], [0]
    sample = head.sample

    def timed_sample(*args, **kwargs):
        start = time.perf_counter()
        result = sample(*args, **kwargs)
        head_seconds[0] += time.perf_counter() - start
        head_calls[0] += 1
        return result

    head.sample = timed_sample  # an instance attribute: only this model copy is timed
    with torch.inference_mode():
        for index, batch in enumerate(stream):
            # seeded as `evaluate` seeds a batch; skeleton metrics only (no mesh needed)
            evaluation.update_skeletons(batch, torch.Generator().manual_seed(seed + index))
    values = evaluation.skeleton.compute()
    # a head call draws one joint for every sequence of the batch at once
    return values | {
        "joints": float(evaluation.predicted_joints.compute()),
        "head_ms": 1e3 * head_seconds[0] / head_calls[0],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="shipped", help="shipped, a model folder or a .ckpt")
    parser.add_argument("--data", default="data/synthetic_test/*.tar")
    parser.add_argument("--steps", type=int, nargs="+", default=[50, 25, 20, 10])
    parser.add_argument("--samples", type=int, help="skeletons per shape (default: the model's)")
    parser.add_argument("--temperature", type=float, help="diffusion noise (default: the model's)")
    parser.add_argument("--pointer-temperature", type=float, help="joint pointer (default: the model's)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    path = resolve_model_path(None if args.model == "shipped" else args.model)
    model = load_model(path)
    generation = generation_of(model).overridden(
        args.temperature, args.pointer_temperature, args.samples, RigOptions.samples
    )
    print(machine())
    print(
        f"model {args.model} (trained with sampling_steps = {model.config.sampling_steps}), data {args.data}, "
        f"best of {generation.num_samples} skeleton(s) per shape at temperature {generation.temperature} "
        f"(pointer {generation.pointer_temperature}), seed {args.seed}"
    )
    rows = {
        steps: score(with_sampling_steps(model, steps), args.data, generation, args.seed)
        for steps in args.steps
    }
    reference = rows[args.steps[0]]
    print(f"| steps | {' | '.join(SHOWN)} | joints | head ms per joint | head time vs {args.steps[0]} |")
    print("|---" * (len(SHOWN) + 4) + "|")
    for steps, row in rows.items():
        print(
            f"| {steps} | {' | '.join(f'{row[k]:.3f}' for k in SHOWN)} | {row['joints']:.1f} | "
            f"{row['head_ms']:.2f} | {row['head_ms'] / reference['head_ms']:.2f} |"
        )
    print(
        f"shapes: {int(reference['num_shapes'])}; time per joint is per call, which draws the joint "
        "of every shape of a batch of 8 at once"
    )
    print(load_average())


if __name__ == "__main__":
    main()
