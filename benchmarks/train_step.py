"""Training-step speed of RigAnything on this machine, and the cost of the skeleton metrics.

    python benchmarks/train_step.py [--presets small paper] [--batch 16 2] [--rounds 2]
                                    [--profile paper] [--metric-shapes 32] [--threads N]
                                    [--adamw-loop]

A preset may carry replaced fields (`small:width=256,num_points=256`, harness.network_config), so
that a variant and the preset are timed in the same rounds.

Training step = forward (the three losses) + backward + gradient clipping at 1.0 + AdamW step,
fp32, train mode, on a random batch in the layout of docs/contracts.md (joint counts uniform in
7..63 like the synthetic data, random trees, softmax skin weights). For every preset it prints
samples/s; the FLOPs of one step as `torch.utils.flop_counter.FlopCounterMode` counts them
(matmuls and attention, forward and backward; not the optimizer's elementwise work), with the
share of attention in them; the achieved FLOP/s; and that as a fraction of the FLOP/s of a
2048 x 2048 fp32 matmul measured in the same rounds. Target for `paper`: >= 40%.
`--profile PRESET ...` adds a torch.profiler table of one step of each (self CPU time by op, and
its share in matmuls, attention and the rest). `--adamw-loop` adds a row per preset with torch's
per-parameter AdamW loop in place of training's fused AdamW (rig_lightning.training.adamw), on
the same batch and in the same rounds.

Then the skeleton metrics against generation: the `small` preset generates 32 skeletons of
exactly 64 joints in one batch; `SkeletonMetrics.update + compute` scores them against random GT
trees of 64 joints. Prints both times and metrics / generation (target: well under 1, so that a
validation's time goes to the model, not to scoring it).

All times are the best of `rounds` round-robin rounds (benchmarks/harness.py).
"""

from __future__ import annotations

import argparse
from collections import defaultdict

import torch
from harness import load_average, machine, round_robin_best, working_model
from torch.profiler import ProfilerActivity, profile
from torch.utils import flop_counter

from rig_lightning.metrics import SkeletonMetrics
from rig_lightning.training import adamw, network_inputs

MATMUL_SIZE = 2048


def random_batch(
    batch: int, num_points: int, max_joints: int, joint_range: tuple[int, int], generator: torch.Generator
) -> dict[str, torch.Tensor]:
    """A batch in the layout of docs/contracts.md: points in the model frame's box, unit normals,
    K ~ U[joint_range] joints per shape forming a random tree (parent index < own index; the
    order matters to no cost), skin weights softmax(random) over the K joints, feature size
    0.02..0.1. Padding as the collate function makes it."""
    lo, hi = joint_range
    counts = torch.randint(lo, hi + 1, (batch,), generator=generator)
    joints = torch.zeros(batch, max_joints, 3)
    parents = torch.full((batch, max_joints), -1, dtype=torch.long)
    skin = torch.zeros(batch, num_points, max_joints)
    feature_size = torch.zeros(batch, max_joints)
    for b, k in enumerate(counts.tolist()):
        for j in range(1, k):
            parents[b, j] = int(torch.randint(0, j, (1,), generator=generator))
            bone = torch.nn.functional.normalize(torch.randn(3, generator=generator), dim=0)
            joints[b, j] = joints[b, parents[b, j]] + 0.1 * bone
        skin[b, :, :k] = torch.randn(num_points, k, generator=generator).mul(3).softmax(-1)
        feature_size[b, :k] = 0.02 + 0.08 * torch.rand(k, generator=generator)
    return {
        "points": torch.rand(batch, num_points, 3, generator=generator) - 0.5,
        "normals": torch.nn.functional.normalize(
            torch.randn(batch, num_points, 3, generator=generator), dim=-1
        ),
        "joints": joints,
        "parents": parents,
        "num_joints": counts,
        "skin": skin,
        "joint_mask": torch.arange(max_joints)[None] < counts[:, None],
        "feature_size": feature_size,
    }


def training_step(preset: str, batch_size: int, generator: torch.Generator, adamw_loop: bool = False):
    """(step function, batch, parameter count) for the preset: one call of the function is one
    full optimizer step. `adamw_loop`: torch's per-parameter AdamW loop instead of training's
    fused one (the same parameter groups)."""
    model = working_model(preset).train()
    c = model.config
    batch = random_batch(batch_size, c.num_points, c.max_joints, (7, min(63, c.max_joints)), generator)
    inputs = network_inputs(batch)
    optimizer = adamw(model, lr=3e-4, weight_decay=0.05, betas=(0.9, 0.95))  # training's optimizer
    if adamw_loop:
        groups = [{"params": g["params"], "weight_decay": g["weight_decay"]} for g in optimizer.param_groups]
        optimizer = torch.optim.AdamW(groups, lr=3e-4, betas=(0.9, 0.95), foreach=False)

    def step() -> None:
        optimizer.zero_grad(set_to_none=True)
        model(**inputs)["loss"].backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        optimizer.step()

    return step, batch, sum(p.numel() for p in model.parameters())


def _cpu_attention_flops(query, key, value, *args, out_shape=None, **kwargs) -> int:
    return flop_counter.sdpa_flop_count(query, key, value)


def _cpu_attention_backward_flops(grad_out, query, key, value, *args, out_shape=None, **kwargs) -> int:
    return flop_counter.sdpa_backward_flop_count(grad_out, query, key, value)


# torch 2.13's FlopCounterMode has formulas for the CUDA attention kernels only; the CPU kernel
# that scaled_dot_product_attention dispatches to (with or without a mask) counted as 0 FLOPs.
CPU_ATTENTION = {
    torch.ops.aten._scaled_dot_product_flash_attention_for_cpu: _cpu_attention_flops,
    torch.ops.aten._scaled_dot_product_flash_attention_for_cpu_backward: _cpu_attention_backward_flops,
}


def counted_flops(step) -> tuple[int, int]:
    """(all FLOPs, attention FLOPs) of one call of `step` (also its warm-up)."""
    with flop_counter.FlopCounterMode(display=False, custom_mapping=CPU_ATTENTION) as counter:
        step()
    by_op = counter.get_flop_counts()["Global"]
    return counter.get_total_flops(), sum(by_op.get(op, 0) for op in CPU_ATTENTION)


def square_matmul():
    """A function that multiplies two fixed MATMUL_SIZE^2 fp32 matrices (the peak reference)."""
    a, b = torch.randn(2, MATMUL_SIZE, MATMUL_SIZE)
    return lambda: a @ b


def print_profile(preset: str, step) -> None:
    """Self CPU time of one step by op, and its share in matmuls, attention and the rest."""
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        step()
    events = prof.key_averages()
    print(f"\nprofile of one `{preset}` step (self CPU time):")
    print(events.table(sort_by="self_cpu_time_total", row_limit=15, max_name_column_width=56))
    groups = defaultdict(float)
    for e in events:
        name = e.key
        kind = (
            "attention"
            if "attention" in name
            else "matmul"
            if name in ("aten::mm", "aten::addmm", "aten::bmm", "aten::baddbmm")
            else "other"
        )
        groups[kind] += e.self_cpu_time_total
    total = sum(groups.values())
    print(
        "share of self CPU time: "
        + ", ".join(
            f"{kind} {100 * t / total:.0f}%" for kind, t in sorted(groups.items(), key=lambda x: -x[1])
        )
    )


def metrics_vs_generation(shapes: int, joints: int, rounds: int, generator: torch.Generator):
    """Best seconds of generating `shapes` skeletons of `joints` joints (small preset, one batch)
    and of scoring them with SkeletonMetrics against random GT trees of as many joints."""
    model = working_model("small").eval()
    gt = random_batch(shapes, model.config.num_points, joints, (joints, joints), generator)
    predicted = []

    def generate() -> None:
        gen = torch.Generator().manual_seed(0)
        with torch.inference_mode():
            predicted[:] = model.generate(
                gt["points"], gt["normals"], max_joints=joints, min_joints=joints, generator=gen
            )

    def score() -> None:
        metric = SkeletonMetrics()
        metric.update(
            [s.joints for s in predicted],
            [s.parents for s in predicted],
            list(gt["joints"]),
            list(gt["parents"]),
            list(gt["feature_size"]),
        )
        metric.compute()

    generate()  # the skeletons to score exist before the first round
    return round_robin_best({"generation": generate, "metrics": score}, rounds)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", default=["small", "paper"])
    parser.add_argument(
        "--batch",
        nargs="+",
        type=int,
        default=[16, 2],
        help="batch size of each preset, in the order of --presets",
    )
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--profile", nargs="*", default=[], metavar="PRESET")
    parser.add_argument("--metric-shapes", type=int, default=32)
    parser.add_argument("--metric-joints", type=int, default=64)
    parser.add_argument("--threads", type=int, default=torch.get_num_threads())
    parser.add_argument(
        "--adamw-loop",
        action="store_true",
        help="also time every preset with torch's per-parameter AdamW loop",
    )
    args = parser.parse_args()
    if len(args.batch) != len(args.presets):
        parser.error("give one --batch per preset")
    if not set(args.profile) <= set(args.presets):
        parser.error("--profile takes presets that are also in --presets")
    torch.set_num_threads(args.threads)
    generator = torch.Generator().manual_seed(0)

    print(f"machine: {machine()}")
    steps, flops, attention, tokens, params = {}, {}, {}, {}, {}
    rows = []  # (row name, batch size)
    for preset, batch_size in zip(args.presets, args.batch):
        variants = [(preset, False)] + ([(f"{preset} [AdamW loop]", True)] if args.adamw_loop else [])
        state = generator.get_state()
        for name, adamw_loop in variants:
            generator.set_state(state)  # both optimizers of a preset step on the same batch
            steps[name], batch, params[name] = training_step(preset, batch_size, generator, adamw_loop)
            flops[name], attention[name] = counted_flops(steps[name])  # also the warm-up
            tokens[name] = batch["points"].shape[1] + 1 + int(batch["num_joints"].max())
            rows.append((name, batch_size))
    best = round_robin_best({"matmul": square_matmul(), **steps}, args.rounds)
    peak = 2 * MATMUL_SIZE**3 / best["matmul"]

    print(f"fp32 matmul {MATMUL_SIZE}^2: {peak / 1e9:.1f} GFLOP/s")
    name_width = max(6, *(len(name) for name, _ in rows))
    print(
        f"| {'preset':<{name_width}} | {'params':>7} | {'batch':>5} | {'tokens':>6} | {'s / step':>8} | "
        f"{'samples/s':>9} | {'GFLOP / step':>12} | {'attention':>9} | {'GFLOP/s':>7} | "
        f"{'of matmul':>9} |"
    )
    print("|" + "|".join("-" * (w + 2) for w in (name_width, 7, 5, 6, 8, 9, 12, 9, 7, 9)) + "|")
    for preset, batch_size in rows:
        seconds = best[preset]
        achieved = flops[preset] / seconds
        print(
            f"| {preset:<{name_width}} | {params[preset] / 1e6:6.1f}M | {batch_size:>5} | "
            f"{tokens[preset]:>6} | {seconds:8.2f} | {batch_size / seconds:9.2f} | "
            f"{flops[preset] / 1e9:12.1f} | {100 * attention[preset] / flops[preset]:8.0f}% | "
            f"{achieved / 1e9:7.1f} | {100 * achieved / peak:8.0f}% |"
        )
    if "paper" in best:
        fraction = flops["paper"] / best["paper"] / peak
        print(
            f"paper: achieved / matmul FLOP/s = {100 * fraction:.0f}%  (target >= 40%: "
            f"{'met' if fraction >= 0.4 else 'MISSED'})"
        )
    for preset in args.profile:
        print_profile(preset, steps[preset])

    times = metrics_vs_generation(args.metric_shapes, args.metric_joints, args.rounds, generator)
    ratio = times["metrics"] / times["generation"]
    print(f"\nsmall preset, {args.metric_shapes} shapes x {args.metric_joints} joints (forced):")
    print(f"generation (one batch, KV cache)       {times['generation']:7.2f} s")
    print(f"SkeletonMetrics.update + compute       {times['metrics']:7.2f} s")
    print(
        f"metrics / generation = {ratio:.2f}  (target well under 1, here < 0.5: "
        f"{'met' if ratio < 0.5 else 'MISSED'})"
    )
    print(load_average())


if __name__ == "__main__":
    main()
