"""The joint pointer: its target distribution, its logits, its distance features and the joints
it samples, by hand."""

from __future__ import annotations

import math

import torch

from rig_lightning.model import RigAnything
from rig_lightning.model.heads import (NO_JOINT, JointPointer, first_distances, next_distances,
                                       prefix_distances)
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
    joint = model.sample_joint(context, shape, points, 1.0, torch.Generator().manual_seed(5))

    generator = torch.Generator().manual_seed(5)  # the same draws: the choices, then the head's
    torch.multinomial(torch.ones(3, 5), 1, generator=generator)
    chosen = torch.tensor([2, 3, 3])  # the end reads the last point
    conditioned = pointer.conditioned(context, shape[torch.arange(3), chosen])
    offset = model.joint_head.sample(conditioned, 1.0, generator)
    torch.testing.assert_close(joint[:2], points[[0, 1], [2, 3]] + offset[:2])
    torch.testing.assert_close(joint[2], torch.tensor(END_JOINT))
    # temperature 0: the most likely candidate (no draw for the choice), the same choices
    greedy = model.sample_joint(context, shape, points, 0.0, torch.Generator().manual_seed(5))
    offset = model.joint_head.sample(conditioned, 0.0, torch.Generator().manual_seed(5))
    torch.testing.assert_close(greedy[:2], points[[0, 1], [2, 3]] + offset[:2])
    torch.testing.assert_close(greedy[2], torch.tensor(END_JOINT))


def test_prefix_distances_by_hand_and_one_joint_at_a_time():
    joints = torch.tensor([[[0.1, 0.2, 0.0], [0.0, 0.5, 0.3]]])  # (1, 2, 3)
    features = prefix_distances(POINTS, joints)  # (1, 3, L, 2)
    to_first = torch.tensor([0.09, 0.33, 0.30, 0.10]).sqrt()  # |point - joint 0|, by hand
    to_second = torch.tensor([0.10, 0.42, 0.89, 0.09]).sqrt()
    nearest = torch.tensor([0.09, 0.33, 0.30, 0.09]).sqrt()
    torch.testing.assert_close(features[0, 0], torch.full((4, 2), NO_JOINT))
    torch.testing.assert_close(features[0, 1], torch.stack([to_first, to_first], -1))
    torch.testing.assert_close(features[0, 2], torch.stack([nearest, to_second], -1))
    stepped = [first_distances(POINTS)]
    for k in range(2):
        stepped.append(next_distances(stepped[-1], POINTS, joints[:, k]))
    torch.testing.assert_close(torch.stack(stepped, 1), features)


def test_distance_bias_starts_at_zero_and_shifts_the_point_logits_only():
    torch.manual_seed(0)
    model = RigAnything.from_preset("tiny", joint_pointer=True, pointer_distances=True)
    pointer, width = model.pointer, model.config.width
    context, shape = torch.randn(1, 2, width), torch.randn(1, 4, width)
    distances = prefix_distances(POINTS, torch.tensor([[[0.1, 0.2, 0.0]]]))  # (1, 2, L, 2)
    plain = pointer.logits(context, shape, distances)
    bias_mlp, pointer.distance_bias = pointer.distance_bias, None
    torch.testing.assert_close(plain, pointer.logits(context, shape))  # zero-initialised bias
    pointer.distance_bias = bias_mlp
    with torch.no_grad():  # bias = -relu-ish(...) replaced by a readable one: -(nearest / 0.1)
        bias_mlp[0].weight.copy_(torch.tensor([[1.0, 0.0]] + [[0.0, 0.0]] * 15))
        bias_mlp[0].bias.fill_(100.0)  # GELU(x) = x for x >> 0
        bias_mlp[2].weight.copy_(torch.tensor([[-1.0] + [0.0] * 15]))
        bias_mlp[2].bias.fill_(100.0)
    shifted = pointer.logits(context, shape, distances)
    expected = -distances[..., 0] / 0.1  # (1, 2, L): -(d / unit + 100) + 100
    torch.testing.assert_close(shifted[..., :4] - plain[..., :4], expected, atol=1e-3, rtol=0)
    torch.testing.assert_close(shifted[..., 4], plain[..., 4])  # the end candidate: no bias


def test_generation_reads_the_distances_that_training_computes():
    torch.manual_seed(0)
    model = RigAnything.from_preset("tiny", joint_pointer=True, pointer_distances=True).eval()
    with torch.no_grad():
        model.pointer.distance_bias[-1].weight.normal_(std=1.0)  # a bias that changes the choices
    points = torch.rand(2, 32, 3) - 0.5
    normals = torch.nn.functional.normalize(torch.randn(2, 32, 3), dim=-1)
    recorded, logits = [], model.pointer.logits
    model.pointer.logits = lambda *args: recorded.append(logits(*args)) or recorded[-1]
    skeletons = model.generate(points, normals, max_joints=6, min_joints=6,
                               generator=torch.Generator().manual_seed(1))
    model.pointer.logits = logits
    generated = torch.cat(recorded, dim=1)  # (2, 6, L + 1): the logits of the 6 draws
    joints = torch.stack([s.joints for s in skeletons])
    parents = torch.stack([s.parents for s in skeletons])
    with torch.no_grad():
        shape, out = model.encode(points, normals, joints, parents)  # contexts Z_0 .. Z_6
        forced = logits(out[:, :6], shape, prefix_distances(points, joints)[:, :6])
    torch.testing.assert_close(generated, forced, atol=1e-4, rtol=0)
