"""Generation speed of RigAnything: shape prefill vs. cached and uncached skeleton generation.

    python benchmarks/generation.py [--preset paper] [--points 1024] [--joints 64]
                                    [--uncached-joints 4] [--repeats 3] [--threads N]

Times are the best of `repeats` round-robin rounds (benchmarks/harness.py: a busy spell of a
shared machine hits every item alike); batch 1, fp32, eval mode, random weights, with the head's
zero init replaced by small random weights so that every step does its real work:
- prefill: shape tokenizer + one transformer pass over the L shape tokens, filling the KV cache;
- cached: `generate(min_joints=max_joints=joints)` with the KV cache (prefill included); its
  per-joint cost is (cached(joints) - cached(1)) / (joints - 1);
- head: the joint head's 50-step sampling alone, once per joint;
- decode: the transformer alone on `joints` single-token steps against the filled cache;
- uncached: `generate(..., use_kv_cache=False)` for `uncached-joints` joints; every step reruns
  the whole sequence, so its per-joint cost is extrapolated linearly to `joints` joints (a lower
  bound: later steps run longer sequences).
Targets: cached <= 2.5 x prefill; uncached >= 15 x cached.
"""

from __future__ import annotations

import argparse

import torch
from harness import load_average, machine, round_robin_best, working_model


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--points", type=int, default=1024)
    parser.add_argument("--joints", type=int, default=64)
    parser.add_argument("--uncached-joints", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=torch.get_num_threads())
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    model = working_model(args.preset).eval()
    points = torch.rand(1, args.points, 3) - 0.5
    normals = torch.nn.functional.normalize(torch.randn(1, args.points, 3), dim=-1)
    n_params = sum(p.numel() for p in model.parameters())
    max_len = args.points + args.joints + 1

    def prefill():
        tokens = model.shape_tokenizer(points, normals)
        caches = model.transformer.new_caches(1, max_len, tokens)
        model.transformer.prefill(tokens, caches)
        return caches

    def generate(k: int, cache: bool):
        gen = torch.Generator().manual_seed(0)
        return model.generate(points, normals, max_joints=k, min_joints=k, generator=gen, use_kv_cache=cache)

    context = torch.randn(1, model.config.width)

    def head():
        for _ in range(args.joints):
            model.joint_head.sample(context)

    token = torch.randn(1, 1, model.config.width)

    def decode():
        for cache in caches:
            cache.length = args.points  # forget the tokens of the previous round
        for _ in range(args.joints):
            model.transformer.decode(token, caches)

    items = {
        "prefill": prefill,
        "cached": lambda: generate(args.joints, True),
        "cached1": lambda: generate(1, True),
        "head": head,
        "decode": decode,
        "uncached": lambda: generate(args.uncached_joints, False),
    }
    with torch.inference_mode():
        caches = prefill()  # also the warm-up
        best = round_robin_best(items, args.repeats)
    t_prefill, t_cached, t_head, t_decode = (best[k] for k in ("prefill", "cached", "head", "decode"))
    per_joint_cached = (t_cached - best["cached1"]) / (args.joints - 1)
    per_joint_uncached = best["uncached"] / args.uncached_joints
    t_uncached = per_joint_uncached * args.joints

    print(f"machine: {machine()}")
    print(
        f"preset {args.preset}: {n_params / 1e6:.1f} M parameters, {args.points} points, "
        f"{args.joints} joints forced, batch 1, fp32, best of {args.repeats} rounds"
    )
    print(f"| {'what':<46} | {'seconds':>8} | {'ms / joint':>10} |")
    print(f"|{'-' * 48}|{'-' * 10}|{'-' * 12}|")
    rows = [
        ("shape prefill", t_prefill, None),
        (f"cached generation, {args.joints} joints (incl. prefill)", t_cached, per_joint_cached),
        (f"  of which transformer decode ({args.joints} tokens)", t_decode, t_decode / args.joints),
        (
            f"  of which joint head sampling ({model.config.sampling_steps} steps)",
            t_head,
            t_head / args.joints,
        ),
        (
            f"uncached generation, {args.uncached_joints} joints (measured)",
            best["uncached"],
            per_joint_uncached,
        ),
        (f"uncached generation, {args.joints} joints (extrapolated)", t_uncached, per_joint_uncached),
    ]
    for name, seconds, per_joint in rows:
        pj = f"{per_joint * 1e3:10.1f}" if per_joint is not None else " " * 10
        print(f"| {name:<46} | {seconds:8.2f} | {pj} |")
    ratio_prefill = t_cached / t_prefill
    ratio_cache = t_uncached / t_cached
    print(
        f"cached / prefill   = {ratio_prefill:5.2f}  (target <= 2.5: "
        f"{'met' if ratio_prefill <= 2.5 else 'MISSED'})"
    )
    print(
        f"uncached / cached  = {ratio_cache:5.1f}  (target >= 15: {'met' if ratio_cache >= 15 else 'MISSED'})"
    )
    print(load_average())


if __name__ == "__main__":
    main()
