"""The next-joint head alone, on a fixed conditioning: how many steps it needs to learn a
distribution of joints when the context is already perfect.

    python studies/head_alone.py [--steps 1000] [--every 250] [--threads 2]

Set-up: 64 fixed random contexts (N(0, 1) vectors of the `small` width, 256); context c has
1 to 3 "sibling" modes, points drawn uniformly in [-0.4, 0.4]^3 (metric frame). A training step
takes 256 (context, mode) pairs, each pair's mode chosen at random, and runs the head's own
loss (`DiffusionJointHead.loss` with its noise copies, or the L2 head's MSE) and AdamW. Every
`--every` steps it samples 8 joints per context (50 sampling steps, temperature 1) and prints:
- error: mean distance of a sample to the nearest mode of its context (metric units; the
  learning-speed target, CD-J2J <= 0.05 within 30 minutes, is in the same frame),
- coverage: the share of modes with a sample within 0.05.
The L2 head can only learn the mean of the modes: its error stays at the modes' spread.
Variants (3 blocks): the head of the old `small` preset (256 wide, 8 noise copies, eps), then
one change each: the diffusion target scale, the noise copies per joint, the learning rate, the
head width, the v target; then the head of the new `small` (128 wide, 4 copies, v).
The printed s / step is training time only (it includes no sampling).
"""

from __future__ import annotations

import argparse
import time

import torch

from rig_lightning.model.rig_anything import RigAnything

CONTEXT_WIDTH = 256
NUM_CONTEXTS = 64
PAIRS_PER_STEP = 256
SAMPLES_PER_CONTEXT = 8
HIT_RADIUS = 0.05

VARIANTS = {  # name: (head kind, head width, joint_scale, noise copies, lr, diffusion target)
    "old small (w256, scale 4, x8, lr 1e-3, eps)": ("diffusion", 256, 4.0, 8, 1e-3, "eps"),
    "scale 1": ("diffusion", 256, 1.0, 8, 1e-3, "eps"),
    "x1 noise copy": ("diffusion", 256, 4.0, 1, 1e-3, "eps"),
    "x4 noise copies": ("diffusion", 256, 4.0, 4, 1e-3, "eps"),
    "lr 3e-3": ("diffusion", 256, 4.0, 8, 3e-3, "eps"),
    "width 128": ("diffusion", 128, 4.0, 8, 1e-3, "eps"),
    "width 128, x4 noise copies": ("diffusion", 128, 4.0, 4, 1e-3, "eps"),
    "v target": ("diffusion", 256, 4.0, 8, 1e-3, "v"),
    "width 128, x4, v target (new small)": ("diffusion", 128, 4.0, 4, 1e-3, "v"),
    "L2 head (lr 1e-3)": ("l2", 256, 4.0, 1, 1e-3, "eps"),
}


def make_task(generator: torch.Generator) -> tuple[torch.Tensor, list[torch.Tensor]]:
    """Fixed contexts (C, d) and each context's modes (m_c, 3)."""
    contexts = torch.randn(NUM_CONTEXTS, CONTEXT_WIDTH, generator=generator)
    counts = torch.randint(1, 4, (NUM_CONTEXTS,), generator=generator)
    modes = [(torch.rand(int(m), 3, generator=generator) - 0.5) * 0.8 for m in counts]
    return contexts, modes


def build_head(kind: str, width: int, joint_scale: float, batch_mul: int, target: str) -> torch.nn.Module:
    """A head of 3 blocks on `small`'s context width, initialised as `RigAnything._init_weights`
    does it."""
    network = RigAnything.from_preset(
        "tiny",
        width=CONTEXT_WIDTH,
        heads=4,
        head_width=width,
        head_depth=3,
        joint_head=kind,
        joint_scale=joint_scale,
        diffusion_batch_mul=batch_mul,
        diffusion_target=target,
    )
    return network.joint_head


@torch.no_grad()
def score(head, contexts, modes, generator) -> tuple[float, float]:
    """(mean distance of a sample to its nearest mode, share of modes hit within HIT_RADIUS)."""
    head.eval()
    repeated = contexts.repeat_interleave(SAMPLES_PER_CONTEXT, dim=0)
    samples = head.sample(repeated, 1.0, generator).view(NUM_CONTEXTS, SAMPLES_PER_CONTEXT, 3)
    head.train()
    errors, hits, total = [], 0, 0
    for drawn, centres in zip(samples, modes):
        distance = torch.cdist(drawn, centres)  # (samples, modes)
        errors.append(distance.min(dim=1).values)
        hits += int((distance.min(dim=0).values < HIT_RADIUS).sum())
        total += len(centres)
    return float(torch.cat(errors).mean()), hits / total


def run_variant(name, kind, width, joint_scale, batch_mul, lr, target, steps, every) -> list[tuple]:
    torch.manual_seed(0)
    generator = torch.Generator().manual_seed(0)
    contexts, modes = make_task(generator)
    head = build_head(kind, width, joint_scale, batch_mul, target)
    optimizer = torch.optim.AdamW(head.parameters(), lr=lr, weight_decay=0.0)
    rows, trained = [], 0.0
    for step in range(1, steps + 1):
        start = time.perf_counter()
        index = torch.randint(0, NUM_CONTEXTS, (PAIRS_PER_STEP,), generator=generator)
        pick = [int(torch.randint(0, len(modes[i]), (1,), generator=generator)) for i in index]
        targets = torch.stack([modes[i][j] for i, j in zip(index.tolist(), pick)])
        loss = head.loss(contexts[index], targets)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        trained += time.perf_counter() - start
        if step % every == 0:
            error, coverage = score(head, contexts, modes, torch.Generator().manual_seed(1))
            rows.append((step, trained, loss.item(), error, coverage))
            print(
                f"  {name:40s} step {step:5d} ({trained:5.1f} s): loss {loss.item():.3f}, "
                f"error {error:.3f}, coverage {coverage:.2f}",
                flush=True,
            )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--every", type=int, default=250)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--only", nargs="*", help="run only the variants whose name has this text")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    spread = make_task(torch.Generator().manual_seed(0))[1]
    mean_spread = torch.cat([(m - m.mean(0)).norm(dim=1) for m in spread]).mean()
    print(
        f"{NUM_CONTEXTS} contexts, 1-3 modes each; distance of a mode to its context's mean "
        f"(what an L2 head can reach): {float(mean_spread):.3f}"
    )
    results = {}
    for name, (kind, width, scale, mul, lr, target) in VARIANTS.items():
        if args.only and not any(text in name for text in args.only):
            continue
        results[name] = run_variant(name, kind, width, scale, mul, lr, target, args.steps, args.every)
    print(
        "\n| variant | "
        + " | ".join(f"step {row[0]}" for row in next(iter(results.values())))
        + " | s / step |"
    )
    print("|---|" + "---|" * (len(next(iter(results.values()))) + 1))
    for name, rows in results.items():
        cells = " | ".join(f"{error:.3f} / {coverage:.2f}" for _, _, _, error, coverage in rows)
        print(f"| {name} | {cells} | {rows[-1][1] / rows[-1][0]:.4f} |")
    print("cells: error (metric units) / coverage")


if __name__ == "__main__":
    main()
