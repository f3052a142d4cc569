"""Config presets and the training losses of RigAnything."""

from __future__ import annotations

import json
import math
from dataclasses import asdict

import pytest
import torch
import torch.nn.functional as F

from rig_lightning.model import PRESETS, RigAnything, RigAnythingConfig
from rig_lightning.model.rig_anything import END_JOINT
from rig_lightning.model.tokenizers import FourierFeatures

from .model_helpers import random_batch


def test_presets_and_overrides():
    assert set(PRESETS) == {"paper", "small", "base", "tiny"}
    base = RigAnythingConfig.from_preset("base")  # `small` scaled up, its heads and settings kept
    assert (base.num_points, base.width, base.depth, base.heads) == (256, 256, 6, 8)
    assert base.joint_pointer and base.diffusion_target == PRESETS["small"].diffusion_target
    paper = RigAnythingConfig.from_preset("paper")
    assert (paper.depth, paper.width, paper.heads, paper.mlp_hidden) == (12, 1024, 16, 4096)
    assert (paper.num_points, paper.max_joints) == (1024, 64)
    assert (paper.diffusion_steps, paper.sampling_steps) == (1000, 50)
    small = RigAnythingConfig.from_preset("small", depth=5, joint_head="l2")
    assert small.depth == 5 and small.joint_head == "l2" and PRESETS["small"].depth == 4
    with pytest.raises(KeyError):
        RigAnythingConfig.from_preset("huge")
    with pytest.raises(ValueError):
        RigAnythingConfig.from_preset("tiny", heads=3)
    with pytest.raises(ValueError):
        RigAnythingConfig.from_preset("tiny", joint_head="mse")
    with pytest.raises(ValueError, match="diffusion_target"):
        RigAnythingConfig.from_preset("tiny", diffusion_target="x0")


def test_config_round_trips_through_json_and_rebuilds_the_network(tiny):
    text = json.dumps(asdict(tiny.config))
    rebuilt = RigAnything(RigAnythingConfig(**json.loads(text)))
    assert rebuilt.config == tiny.config
    state = tiny.state_dict()
    assert not any("schedule" in key for key in state)  # derived buffers are not saved
    rebuilt.load_state_dict(state)
    batch = random_batch(16, 16, [3, 5])
    torch.manual_seed(0)
    a = tiny(**batch)
    torch.manual_seed(0)
    b = rebuilt(**batch)
    assert all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize(
    "overrides",
    [
        {},
        {"joint_head": "l2"},
        {"use_normals": False},
        {"fourier_frequencies": 0},
        {"fourier_frequencies": 3},
        {"diffusion_target": "v"},
        {"joint_pointer": True},
        {"joint_pointer": True, "joint_head": "l2"},
    ],
)
def test_forward_gives_the_losses_and_trains_every_parameter(overrides):
    torch.manual_seed(0)
    model = RigAnything.from_preset("tiny", **overrides)
    batch = random_batch(32, 16, [1, 4, 9], seed=1)
    losses = model(**batch)
    terms = {"joint", "connect", "skinning"} | ({"pointer"} if model.pointer else set())
    assert set(losses) == terms | {"loss"}
    assert all(v.ndim == 0 and torch.isfinite(v) for v in losses.values())
    torch.testing.assert_close(losses["loss"], sum(losses[k] for k in terms))
    losses["loss"].backward()
    missing = [n for n, p in model.named_parameters() if p.grad is None]
    assert not missing
    assert all(torch.isfinite(p.grad).all() for p in model.parameters())


def test_losses_ignore_padding(tiny):
    batch = random_batch(32, 10, [2, 7], seed=2)
    torch.manual_seed(0)
    base = tiny(**batch)
    # garbage in the padded slots, and a longer padded J
    noisy = {k: v.clone() for k, v in batch.items()}
    pad = torch.arange(10)[None] >= batch["num_joints"][:, None]
    noisy["joints"][pad] = torch.randn(int(pad.sum()), 3)
    longer = {k: v.clone() for k, v in batch.items()}
    longer["joints"] = torch.cat([batch["joints"], torch.zeros(2, 5, 3)], 1)
    longer["parents"] = torch.cat([batch["parents"], torch.full((2, 5), -1)], 1)
    longer["skin_targets"] = torch.cat([batch["skin_targets"], torch.zeros(2, 32, 5)], 2)
    for other in (noisy, longer):
        torch.manual_seed(0)
        losses = tiny(**other)
        for k in base:
            torch.testing.assert_close(losses[k], base[k], atol=1e-5, rtol=0)


def test_connectivity_loss_is_the_bce_of_the_paper():
    """One shape, two joints: the only decisions are joint 1's parent (root, against "self")
    and the end step (self, against joints 0 and 1)."""
    torch.manual_seed(0)
    model = RigAnything.from_preset("tiny")
    batch = random_batch(16, 4, [2], seed=3)
    losses = model(**batch)
    with torch.no_grad():
        _, out = model.encode(
            batch["points"], batch["normals"], batch["joints"][:, :2], batch["parents"][:, :2]
        )
        target = torch.cat([batch["joints"][:, :2], torch.tensor([[END_JOINT]])], 1)
        fused = model.fuse_tokens(out, target, torch.arange(3))
        logits = model.parent_logits(fused, out[:, 1:])[0]  # (3 steps, 3 candidates)

    def bce(scores, label):
        q = scores.softmax(-1)
        y = torch.nn.functional.one_hot(torch.tensor(label), len(q)).float()
        return -(y * q.log() + (1 - y) * (1 - q).log()).sum()

    step1 = bce(logits[1, [0, 2]], 0)  # candidates: joint 0, self; parent is joint 0
    step2 = bce(logits[2], 2)  # candidates: joints 0, 1, self; end of skeleton
    torch.testing.assert_close(losses["connect"], (step1 + step2) / 2, atol=1e-5, rtol=0)


def test_fourier_features_by_hand():
    xyz = torch.tensor([[0.25, 0.0, -0.5]])
    features = FourierFeatures(2)(xyz)
    # (x, y, z), then sin of (x pi, x 2pi, y pi, y 2pi, z pi, z 2pi), then cos of the same
    angles = [math.pi / 4, math.pi / 2, 0.0, 0.0, -math.pi / 2, -math.pi]
    expected = [0.25, 0.0, -0.5] + [math.sin(a) for a in angles] + [math.cos(a) for a in angles]
    torch.testing.assert_close(features, torch.tensor([expected]))
    assert torch.equal(FourierFeatures(0)(xyz), xyz)


def test_end_step_joint_target_lies_outside_every_shape():
    torch.manual_seed(0)
    model = RigAnything.from_preset("tiny", joint_head="l2")
    batch = random_batch(32, 6, [3], seed=2)
    _, contexts = model.encode(
        batch["points"], batch["normals"], batch["joints"][:, :3], batch["parents"][:, :3]
    )  # (1, 4, d): 3 joints + the end step
    target = torch.cat([batch["joints"][0, :3], torch.tensor([END_JOINT])])
    head = model.joint_head
    expected = F.mse_loss(head.mlp(contexts[0]), target * head.joint_scale)
    torch.testing.assert_close(model(**batch)["joint"], expected)
    assert min(abs(c) for c in END_JOINT) > 0.5  # outside [-0.5, 0.5]^3 on every axis


def test_prefix_noise_moves_what_the_skeleton_tokens_see_in_training_only():
    torch.manual_seed(0)
    model = RigAnything.from_preset("tiny", joint_head="l2", prefix_noise=0.01)
    batch = random_batch(32, 40, [40, 40, 40], seed=3)
    seen, targets = [], []
    tokenize, loss = model.skeleton_tokenizer.tokenize, model.joint_head.loss
    model.skeleton_tokenizer.tokenize = lambda j, p: seen.append(j) or tokenize(j, p)
    model.joint_head.loss = lambda c, t: targets.append(t) or loss(c, t)
    model(**batch)  # training mode: noisy tokens
    model.eval()
    model(**batch)  # evaluation: the exact joints
    noise = seen[0] - batch["joints"]
    assert 0.009 < float(noise.std()) < 0.011 and abs(float(noise.mean())) < 0.002  # 360 draws
    assert torch.equal(seen[1], batch["joints"])
    assert torch.equal(targets[0], targets[1])  # the head's targets are the exact joints either way
    with pytest.raises(ValueError, match="prefix_noise"):
        RigAnything.from_preset("tiny", prefix_noise=-0.1)
