"""Skeleton generation: cache equivalence, joint-count rules, tree validity."""

from __future__ import annotations

import pytest
import torch

from rig_lightning.model import RigAnything, Skeleton
from rig_lightning.model.rig_anything import END_JOINT

from .model_helpers import random_batch, randomize_head


def assert_valid(skeleton: Skeleton, min_joints: int, max_joints: int) -> None:
    k = len(skeleton.joints)
    assert max(min_joints, 1) <= k <= max_joints
    assert skeleton.joints.shape == (k, 3) and skeleton.parents.shape == (k,)
    assert skeleton.parents.dtype == torch.long
    assert skeleton.parents[0] == -1
    assert torch.all(skeleton.parents[1:] >= 0)
    assert torch.all(skeleton.parents[1:] < torch.arange(1, k))
    assert torch.isfinite(skeleton.joints).all()


def generate(model, batch, seed=0, **kwargs):
    g = torch.Generator().manual_seed(seed)
    return model.generate(batch["points"], batch["normals"], generator=g, **kwargs)


@pytest.mark.parametrize("num_samples", [1, 2])
def test_cached_generation_equals_recomputation(tiny, num_samples):
    model = randomize_head(tiny)
    batch = random_batch(48, 4, [1] * 4, seed=2)
    cached = generate(model, batch, max_joints=12, num_samples=num_samples, return_all=True)
    fresh = generate(
        model, batch, max_joints=12, num_samples=num_samples, return_all=True, use_kv_cache=False
    )
    lengths = set()
    for group_a, group_b in zip(cached, fresh):
        for a, b in zip(group_a, group_b):
            assert torch.equal(a.parents, b.parents)
            torch.testing.assert_close(a.joints, b.joints, atol=1e-4, rtol=0)
            lengths.add(len(a.joints))
    assert len(lengths) > 1  # sequences of the batch stopped at different steps
    # and the joints really depend on the context (the head is not a constant)
    assert (cached[0][0].joints[0] - cached[1][0].joints[0]).abs().max() > 1e-3


def test_forced_joint_count_gives_exactly_that_many(tiny):
    model = randomize_head(tiny)
    batch = random_batch(32, 4, [1] * 3, seed=3)
    for k in [1, 2, 7, 16]:
        for skeleton in generate(model, batch, max_joints=k, min_joints=k):
            assert len(skeleton.joints) == k
            assert_valid(skeleton, k, k)


def test_min_and_max_joints_bound_every_skeleton(tiny):
    model = randomize_head(tiny)
    with torch.no_grad():
        model.stop_key.mul_(0)  # keep stopping likely so that min_joints matters
    batch = random_batch(32, 4, [1] * 6, seed=4)
    free = generate(model, batch, max_joints=10)
    bounded = generate(model, batch, max_joints=10, min_joints=4)
    for skeleton in free:
        assert_valid(skeleton, 1, 10)
    for skeleton in bounded:
        assert_valid(skeleton, 4, 10)


def test_best_of_samples_is_the_highest_score(tiny):
    model = randomize_head(tiny)
    batch = random_batch(32, 4, [1] * 2, seed=5)
    groups = generate(model, batch, max_joints=8, num_samples=3, return_all=True)
    best = generate(model, batch, max_joints=8, num_samples=3)
    assert len(groups) == 2 and all(len(g) == 3 for g in groups) and len(best) == 2
    for group, chosen in zip(groups, best):
        top = max(group, key=lambda s: s.score)
        assert torch.equal(top.joints, chosen.joints) and chosen.score <= 0
        for skeleton in group:
            assert_valid(skeleton, 1, 8)


@pytest.mark.parametrize(
    "overrides", [{"joint_head": "l2"}, {"diffusion_target": "v"}, {"joint_pointer": True}]
)
def test_variants_without_normals_generate_alike_with_and_without_cache(overrides):
    torch.manual_seed(0)
    model = RigAnything.from_preset("tiny", use_normals=False, **overrides).eval()
    batch = random_batch(32, 4, [1] * 2, seed=6)
    a = model.generate(
        batch["points"], None, max_joints=6, min_joints=6, generator=torch.Generator().manual_seed(0)
    )
    b = model.generate(
        batch["points"],
        None,
        max_joints=6,
        min_joints=6,
        use_kv_cache=False,
        generator=torch.Generator().manual_seed(0),
    )
    for x, y in zip(a, b):
        assert_valid(x, 6, 6)
        assert torch.equal(x.parents, y.parents)
        torch.testing.assert_close(x.joints, y.joints, atol=1e-4, rtol=0)


def test_joint_limits_are_checked(tiny):
    batch = random_batch(16, 4, [1], seed=7)
    limit = tiny.config.max_joints
    for bad in [
        dict(max_joints=0),
        dict(max_joints=4, min_joints=5),
        dict(max_joints=limit + 1, min_joints=limit + 1),
    ]:
        with pytest.raises(ValueError):
            generate(tiny, batch, **bad)
    # a max_joints above the model's limit is capped
    (skeleton,) = generate(tiny, batch, max_joints=limit + 5, min_joints=limit)
    assert len(skeleton.joints) == limit


def test_parents_for_given_joints_repeat_the_generation_choices(tiny):
    """Given the joints a generation sampled, `predict_parents` must make the same greedy
    parent choices (the stop is never the argmax before a skeleton's end)."""
    model = randomize_head(tiny)
    batch = random_batch(48, 4, [1] * 4, seed=2)
    generated = generate(model, batch, max_joints=12)
    parents = model.predict_parents(batch["points"], batch["normals"], [s.joints for s in generated])
    assert len({len(s.joints) for s in generated}) > 1  # uneven lengths in one batch
    for skeleton, predicted in zip(generated, parents):
        assert torch.equal(predicted, skeleton.parents)


def test_parents_for_given_joints_form_a_tree_of_exactly_those_joints(tiny):
    model = randomize_head(tiny)
    batch = random_batch(32, 16, [1, 5, 16], seed=6)
    given = [batch["joints"][b, :k] for b, k in enumerate([1, 5, 16])]
    for joints, parents in zip(given, model.predict_parents(batch["points"], batch["normals"], given)):
        assert_valid(Skeleton(joints, parents), len(joints), len(joints))
    with pytest.raises(ValueError, match="limit"):
        model.predict_parents(
            batch["points"][:1], batch["normals"][:1], [torch.zeros(tiny.config.max_joints + 1, 3)]
        )


def test_score_is_the_mean_of_the_pointer_and_connectivity_log_probabilities():
    """With every logit zero, each choice has a known probability: the pointer's 1 / L at the
    root (where "end" is not allowed) and 1 / (L + 1) at the M - 1 other steps, the parent's
    1 / (k + 1) among k joints and "self" at step k. The greedy pointer and parent take the first
    of tied candidates (point 0, joint 0), so no sequence stops before max_joints."""
    model = RigAnything.from_preset("tiny", joint_pointer=True).eval()
    with torch.no_grad():
        for layer in (model.pointer.query, model.connect.out):
            layer.weight.zero_()
            layer.bias.zero_()
    num_points, max_joints = 32, 5
    batch = random_batch(num_points, 4, [1] * 2, seed=6)
    for skeleton in generate(model, batch, max_joints=max_joints, pointer_temperature=0.0):
        assert len(skeleton.joints) == max_joints
        pointer = -torch.log(torch.tensor(num_points + 0.0)) - (max_joints - 1) * torch.log(
            torch.tensor(num_points + 1.0)
        )
        parents = sum(-torch.log(torch.tensor(k + 1.0)) for k in range(1, max_joints))
        expected = (pointer + parents) / (max_joints + max_joints - 1)
        assert skeleton.score == pytest.approx(float(expected), abs=1e-5)


@pytest.mark.parametrize("min_joints", [0, 1, 3])
def test_the_pointer_end_stops_the_skeleton_but_never_at_the_root_nor_before_min_joints(min_joints):
    """A pointer whose logits always favour "end" by 1e3: the root is a point (the end is masked
    at step 0), and the skeleton ends at the first step the end is allowed, max(min_joints, 1),
    with no joint at END_JOINT. Connectivity never stops it first: "self" scores like any parent
    here, and ties go to joint 0."""
    model = RigAnything.from_preset("tiny", joint_pointer=True).eval()
    width = model.config.width
    with torch.no_grad():
        model.pointer.query.weight.zero_()
        model.pointer.query.bias.fill_(1.0)  # every context asks the same query
        model.pointer.key.weight.zero_()  # every point scores 0
        model.pointer.end_key.fill_(1e3 / width**0.5)  # the end scores 1e3
        model.connect.out.weight.zero_()
        model.connect.out.bias.zero_()
    batch = random_batch(32, 8, [1] * 3, seed=6)
    for skeleton in generate(model, batch, max_joints=8, min_joints=min_joints):
        assert_valid(skeleton, min_joints, 8)
        assert len(skeleton.joints) == max(min_joints, 1)
        far = (skeleton.joints - torch.tensor(END_JOINT)).norm(dim=-1)
        assert torch.all(far > 0.2)  # every joint is near a point of the shape, none is the end
