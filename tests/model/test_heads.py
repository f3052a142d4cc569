"""The joint pointer: its target distribution, its logits and the joints it samples, by hand."""

from __future__ import annotations

import math

import torch

from rig_lightning.model import RigAnything
from rig_lightning.model.heads import JointPointer
from rig_lightning.model.rig_anything import END_JOINT

POINTS = torch.tensor([[[0.1, 0.2, 0.3], [-0.4, 0.0, 0.2], [0.3, -0.3, -0.1], [0.0, 0.5, 0.0]]])


def test_target_weighs_points_by_distance_and_an_end_step_is_the_end_alone():
    pointer = JointPointer(4, spread=0.02)
    joints = torch.tensor([[[0.1, 0.2, 0.33], [0.75, 0.75, 0.75]]])  # a joint near point 0; an end
    target = pointer.target(joints, torch.tensor([[True, False]]), POINTS)  # (1, 2, L + 1)
    distances = torch.linalg.norm(POINTS[0] - joints[0, 0], dim=-1)
    expected = torch.exp(-distances / 0.02) / torch.exp(-distances / 0.02).sum()
    torch.testing.assert_close(target[0, 0], torch.cat([expected, torch.zeros(1)]))
    assert target[0, 0, 0] > 0.999  # 0.03 from point 0, at least 0.3 from the others
    torch.testing.assert_close(target[0, 1], torch.tensor([0.0, 0.0, 0.0, 0.0, 1.0]))


def test_logits_score_the_context_against_each_point_and_the_end():
    width = 4
    pointer = JointPointer(width)
    shape = torch.eye(width)[None]  # point i's feature is e_i
    with torch.no_grad():
        pointer.key.weight.copy_(torch.eye(width))
        pointer.query.weight.copy_(3 * torch.eye(width))
        pointer.query.bias.zero_()
        pointer.end_key.copy_(torch.tensor([0.0, 0.0, 1.0, 1.0]))
    context = torch.eye(width)[None, [2, 0]]  # (1, 2, d): contexts e_2 and e_0
    logits = pointer.logits(context, shape)  # q . k / sqrt(d), q = 3 e_i
    scale = 3 / math.sqrt(width)
    torch.testing.assert_close(logits, scale * torch.tensor([[[0.0, 0, 1, 0, 1], [1, 0, 0, 0, 0]]]))


def test_sampled_joint_is_the_chosen_point_plus_the_head_offset_or_the_end():
    torch.manual_seed(0)
    model = RigAnything.from_preset("tiny", joint_pointer=True).eval()
    width, points = model.config.width, POINTS.expand(3, -1, -1)
    shape = torch.randn(3, 4, width)
    pointer = model.pointer
    with torch.no_grad():  # scores 40 * <context, feature>: context e_0 picks the point whose
        pointer.key.weight.copy_(torch.eye(width))  # feature is e_0, context e_1 the end
        pointer.query.weight.copy_(40 * math.sqrt(width) * torch.eye(width))
        pointer.query.bias.zero_()
        pointer.end_key.copy_(torch.eye(width)[1])
    shape[:, :, :2] = 0
    shape[0, 2, 0] = shape[1, 3, 0] = 1  # sequence 0 points at point 2, sequence 1 at point 3
    context = torch.zeros(3, width)
    context[:2, 0] = 1
    context[2, 1] = 1  # sequence 2 ends
    joint, log_prob, ended = model.sample_joint(context, shape, points, 1.0, torch.Generator().manual_seed(5))

    generator = torch.Generator().manual_seed(5)  # the same draws: the choices, then the head's
    torch.multinomial(torch.ones(3, 5), 1, generator=generator)
    chosen = torch.tensor([2, 3, 3])  # the end reads the last point
    conditioned = pointer.conditioned(context, shape[torch.arange(3), chosen])
    offset = model.joint_head.sample(conditioned, 1.0, generator)
    torch.testing.assert_close(joint[:2], points[[0, 1], [2, 3]] + offset[:2])
    torch.testing.assert_close(joint[2], torch.tensor(END_JOINT))
    assert ended.tolist() == [False, False, True]
    # the score's term: the model's log-probability of each choice (the end is candidate L = 4);
    # these logits make every choice all but certain
    candidates = pointer.logits(context[:, None], shape)[:, 0].log_softmax(-1)
    torch.testing.assert_close(log_prob, candidates[torch.arange(3), torch.tensor([2, 3, 4])])
    assert torch.all(log_prob > -1e-3) and torch.all(log_prob <= 0)
    # temperature 0: the most likely candidate (no draw for the choice), the same choices
    greedy, _, _ = model.sample_joint(context, shape, points, 0.0, torch.Generator().manual_seed(5))
    offset = model.joint_head.sample(conditioned, 0.0, torch.Generator().manual_seed(5))
    torch.testing.assert_close(greedy[:2], points[[0, 1], [2, 3]] + offset[:2])
    torch.testing.assert_close(greedy[2], torch.tensor(END_JOINT))
    # the pointer's own temperature: 0 takes the choice without a draw, and the head's noise
    # keeps temperature 1, so the head's draws come first from the generator
    greedy_choice, _, _ = model.sample_joint(
        context, shape, points, 1.0, torch.Generator().manual_seed(5), pointer_temperature=0.0
    )
    offset = model.joint_head.sample(conditioned, 1.0, torch.Generator().manual_seed(5))
    torch.testing.assert_close(greedy_choice[:2], points[[0, 1], [2, 3]] + offset[:2])
