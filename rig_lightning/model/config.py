"""Typed configuration of the RigAnything network, with named presets.

Every size of the network lives in `RigAnythingConfig`. The dataclass holds only JSON-friendly
fields, so `dataclasses.asdict(config)` can be written to `config.json` at export and
`RigAnythingConfig(**d)` rebuilds the same network.

Presets:
- ``"paper"``: the sizes of the paper's Implementation Details (12 layers, width 1024, 16 heads,
  MLP 4096, 1024 points, 64 joints, tokenizers 6/3 -> 512 -> 1024, fusing 3072 -> 2048 -> 1024,
  connectivity and skinning 2048 -> 1024 -> 1). The paper does not give the size of the
  diffusion head; we use width 256 and 3 AdaLN blocks (MAR's head shape, narrower because our
  target is a 3-vector; its block weights then fit a core's L2 cache, which halves the cost of
  the 50 sampling steps per joint on a CPU: benchmarks/generation.py).
- ``"small"``: a few million parameters that train usefully on 2 CPU cores; its heads, diffusion
  settings and joint pointer are the ones docs/learning_speed.md found to learn fastest per CPU
  minute.
- ``"base"``: `small` scaled up (256 points, width 256, depth 6) with its heads and settings.
- ``"tiny"``: for unit tests, runs in milliseconds.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

JointHead = Literal["diffusion", "l2"]
DiffusionTarget = Literal["eps", "v"]


@dataclass
class RigAnythingConfig:
    """Sizes and switches of `RigAnything` (all plain ints, floats, bools and strings)."""

    # inputs
    num_points: int = 1024  # L, surface samples per shape to feed (the network accepts any L;
    #                         data loading and the rig command sample this many)
    max_joints: int = 64  # J, longest skeleton; positional embeddings have J + 1 entries
    use_normals: bool = True  # ablation: False tokenizes points alone (normals are ignored)

    # transformer (pre-LN, hybrid mask)
    width: int = 1024  # d, token width
    depth: int = 12  # number of blocks
    heads: int = 16
    mlp_hidden: int = 4096  # hidden width of the block MLP (GELU)

    # tokenizers, fusing, connectivity and skinning MLPs
    tokenizer_hidden: int = 512  # point / joint tokenizer: in -> tokenizer_hidden -> width
    fourier_frequencies: int = 0  # F: xyz -> (xyz, sin/cos(2^k pi xyz), k < F) before the
    #                               tokenizers (0: raw xyz, as the paper)
    fuse_hidden: int = 2048  # F: 3 * width -> fuse_hidden -> width
    pair_hidden: int = 1024  # C and G: 2 * width -> pair_hidden -> 1

    # next-joint head
    joint_head: JointHead = "diffusion"  # "l2" is the deterministic regression ablation
    head_width: int = 256
    head_depth: int = 3  # AdaLN residual blocks (diffusion) or hidden layers (l2)
    joint_scale: float = 4.0  # metric coordinates (in [-0.5, 0.5]) times this are the head's target
    diffusion_steps: int = 1000  # training steps of the cosine schedule
    sampling_steps: int = 50  # respaced steps used for sampling
    diffusion_batch_mul: int = 4  # noise copies of every target joint per training step
    diffusion_target: DiffusionTarget = "eps"  # what the head predicts: the noise (MAR) or v
    joint_pointer: bool = False  # choose an input point (or the end), then the head models the
    #                              joint's offset from it (`JointPointer`; off: absolute, as the paper)

    # training
    prefix_noise: float = 0.0  # std (metric units, per axis) of Gaussian noise on the joints the
    #                            skeleton tokens see in training; the targets stay exact (0: the paper)

    def __post_init__(self) -> None:
        if self.width % self.heads:
            raise ValueError(f"width {self.width} is not divisible by heads {self.heads}")
        if self.joint_head not in ("diffusion", "l2"):
            raise ValueError(f"joint_head must be 'diffusion' or 'l2', got {self.joint_head!r}")
        if self.diffusion_target not in ("eps", "v"):
            raise ValueError(f"diffusion_target must be 'eps' or 'v', got {self.diffusion_target!r}")
        if not 1 <= self.sampling_steps <= self.diffusion_steps:
            raise ValueError("need 1 <= sampling_steps <= diffusion_steps")
        if self.prefix_noise < 0:
            raise ValueError(f"prefix_noise must be >= 0, got {self.prefix_noise}")
        if self.max_joints < 1 or self.diffusion_batch_mul < 1:
            raise ValueError("max_joints and diffusion_batch_mul must be positive")

    @classmethod
    def from_preset(cls, name: str, **overrides) -> RigAnythingConfig:
        """The named preset (``"paper"``, ``"small"``, ``"base"``, ``"tiny"``) with fields replaced by `overrides`."""
        if name not in PRESETS:
            raise KeyError(f"unknown preset {name!r}; choose from {sorted(PRESETS)}")
        return replace(PRESETS[name], **overrides)


PRESETS: dict[str, RigAnythingConfig] = {
    "paper": RigAnythingConfig(),
    "small": RigAnythingConfig(
        # 128 points and width 128: a quarter of the step time of 256 and 256 for a little less
        # learned per sample, so ahead by minutes (docs/learning_speed.md)
        num_points=128,
        max_joints=64,
        width=128,
        depth=4,
        heads=4,
        mlp_hidden=512,
        tokenizer_hidden=128,
        fuse_hidden=256,
        pair_hidden=64,  # docs/learning_speed.md: 256 learned no faster per sample, cost more
        head_width=128,  # as good as 256 alone on a fixed conditioning (studies/head_alone.py)
        head_depth=3,
        sampling_steps=20,  # the metrics of 50 in half the head's time (studies/sampling_steps.py)
        diffusion_batch_mul=4,
        diffusion_target="v",  # half the minutes of eps to a given CD-J2J early in training
        joint_scale=16.0,  # the pointer's offsets (~0.03) then have about unit scale
        joint_pointer=True,  # docs/learning_speed.md: better than random surface points in 6 minutes
        prefix_noise=0.01,  # free per step; ahead of none with one seed, level with another
        #                     (docs/learning_speed.md)
    ),
    "base": RigAnythingConfig(
        # `small` at twice the points and width and 1.5x the depth: the larger candidate the
        # 2-hour comparison of networks measures against `small` (docs/learning_speed.md)
        num_points=256,
        max_joints=64,
        width=256,
        depth=6,
        heads=8,
        mlp_hidden=1024,
        tokenizer_hidden=256,
        fuse_hidden=512,
        pair_hidden=64,
        head_width=128,
        head_depth=3,
        sampling_steps=20,
        diffusion_batch_mul=4,
        diffusion_target="v",
        joint_scale=16.0,
        joint_pointer=True,
        prefix_noise=0.01,
    ),
    "tiny": RigAnythingConfig(
        num_points=64,
        max_joints=64,  # as the data: every synthetic rig fits
        width=64,
        depth=2,
        heads=2,
        mlp_hidden=128,
        tokenizer_hidden=32,
        fuse_hidden=64,
        pair_hidden=64,
        head_width=64,
        head_depth=2,
        diffusion_batch_mul=4,
    ),
}
