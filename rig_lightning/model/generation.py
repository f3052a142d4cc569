"""Autoregressive skeleton generation: one joint per step, shape prefix computed once.

Each step k, for every sequence of the batch at once:
1. the joint head samples j_k from the context Z_k (as an offset from a point chosen by the
   joint pointer when the config has one: `RigAnything.sample_joint`). A pointer's "end" stops
   the sequence (j_k is dropped); it is not allowed at k = 0 nor before `min_joints` joints;
2. k = 0: j_k is the root. k > 0: the fusing module gives Z'_k and the connectivity module scores
   the k earlier joints and "self"; the argmax is the parent, and "self" means stop (j_k is
   dropped). Before `min_joints` joints exist, "self" is not allowed;
3. the new joint is tokenized (root: with itself as parent) and run through the transformer,
   which gives its key and the next context Z_{k+1}.

Parents and the stop are chosen greedily; all randomness comes from the joint's draws (the
pointer's choice of point, when there is one, and the diffusion), which have the same shapes
and order with and without the KV cache, so both paths give the same skeletons for the same
generator. Sequences that stop keep being computed (in lockstep, with their results ignored)
until all have stopped or `max_joints` is reached.

`predict_parents` runs the same loop with the joints given (connectivity with GT joints): step 1
takes j_k from the given skeleton, and the stop is forbidden before its last joint and forced
after it.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from .transformer import hybrid_mask


@dataclass
class Skeleton:
    """A generated skeleton in the model input frame.

    joints: (K, 3) float; parents: (K,) long, -1 for the root, parents[k] < k otherwise;
    score: mean log-probability of the choices made: the joint pointer's points (with a
        pointer), the parents and the stop.
    """

    joints: Tensor
    parents: Tensor
    score: float = 0.0


class _CachedContext:
    """Contexts from a KV cache: the shape prefix once, then one decode per new token.

    `shape` holds the (n, L, d) shape features of every sequence when the model has a joint
    pointer (which reads them), else None.
    """

    def __init__(self, model, shape_tokens: Tensor, repeats: int, max_len: int):
        tf = model.transformer
        self.transformer = tf
        self.caches = tf.new_caches(len(shape_tokens), max_len, shape_tokens)
        shape = tf.prefill(shape_tokens, self.caches)  # one prefill per shape, shared by its samples
        self.shape = shape.repeat_interleave(repeats, dim=0) if model.pointer is not None else None
        for cache in self.caches:
            cache.repeat_interleave(repeats)
        self.bos = model.bos.expand(len(shape_tokens) * repeats, 1, -1)

    def start(self) -> Tensor:
        return self.step(self.bos)

    def step(self, token: Tensor) -> Tensor:
        """Append a (N, 1, d) token; return its (N, d) output."""
        return self.transformer.decode(token, self.caches)[:, -1]


class _RecomputedContext:
    """Contexts without a cache: the whole sequence is run again for every new token."""

    def __init__(self, model, shape_tokens: Tensor, repeats: int, max_len: int):
        self.transformer = model.transformer
        self.tokens = [shape_tokens.repeat_interleave(repeats, dim=0)]
        self.num_shape = shape_tokens.shape[1]
        self.bos = model.bos.expand(len(self.tokens[0]), 1, -1)
        self.shape = None
        if model.pointer is not None:
            # shape tokens see no skeleton token: their outputs are those of the shape tokens alone
            every_shape_token = hybrid_mask(self.num_shape, 0, shape_tokens.device)
            self.shape = self.transformer(self.tokens[0], every_shape_token)

    def start(self) -> Tensor:
        return self.step(self.bos)

    def step(self, token: Tensor) -> Tensor:
        self.tokens.append(token)
        x = torch.cat(self.tokens, dim=1)
        mask = hybrid_mask(self.num_shape, x.shape[1] - self.num_shape, x.device)
        return self.transformer(x, mask)[:, -1]


@torch.no_grad()
def generate(
    model,
    points: Tensor,
    normals: Tensor | None,
    *,
    max_joints: int = 64,
    min_joints: int = 0,
    temperature: float = 1.0,
    num_samples: int = 1,
    generator: torch.Generator | None = None,
    use_kv_cache: bool = True,
    return_all: bool = False,
    pointer_temperature: float | None = None,
) -> list[Skeleton] | list[list[Skeleton]]:
    """Sample skeletons for (B, L, 3) points and normals (model input frame).

    Returns B skeletons; each has between max(min_joints, 1) and max_joints joints, root first,
    parent index < child index. max_joints is capped at the model's `config.max_joints`. With
    num_samples > 1, each shape gets num_samples candidates and the one with the highest `score`
    (mean log-probability of its pointer and connectivity choices) is returned; `return_all=True`
    returns all candidates instead, as B lists of num_samples. `temperature` scales the noise of the
    diffusion steps (MAR's temperature); `pointer_temperature` divides the joint pointer's
    logits (None: `temperature`).
    """
    limit = model.config.max_joints
    if max_joints < 1 or not 0 <= min_joints <= max_joints or min_joints > limit:
        raise ValueError(
            f"need 1 <= max_joints, 0 <= min_joints <= max_joints and min_joints <= "
            f"{limit} (the model's limit); got {min_joints}, {max_joints}"
        )
    max_joints = min(max_joints, limit)
    shape_tokens = model.shape_tokenizer(points, normals)  # (B, L, d)
    context_cls = _CachedContext if use_kv_cache else _RecomputedContext
    ctx = context_cls(model, shape_tokens, num_samples, shape_tokens.shape[1] + max_joints)
    n = len(shape_tokens) * num_samples
    min_count = torch.full((n,), min_joints, dtype=torch.long, device=points.device)
    skeletons = _autoregress(
        model,
        ctx,
        points.repeat_interleave(num_samples, dim=0),
        max_joints,
        min_count,
        temperature,
        pointer_temperature,
        generator,
    )
    groups = [skeletons[b * num_samples : (b + 1) * num_samples] for b in range(n // num_samples)]
    if return_all:
        return groups
    return [max(group, key=lambda s: s.score) for group in groups]


@torch.no_grad()
def predict_parents(model, points: Tensor, normals: Tensor | None, joints: list[Tensor]) -> list[Tensor]:
    """Parents predicted for given joints (connectivity with GT joints, RigNet's protocol).

    `joints` holds B (K_b, 3) tensors in BFS order (model input frame). The generation loop runs
    with joint k taken from `joints` instead of the joint head, the stop forbidden before K_b
    and forced after it, so every joint's parent is chosen from the skeleton built so far, as at
    generation time. Returns B (K_b,) long tensors, -1 for the root.
    """
    counts = torch.tensor([len(j) for j in joints], device=points.device)
    kmax = int(counts.max())
    if kmax > model.config.max_joints:
        raise ValueError(f"{kmax} joints exceed the model's limit of {model.config.max_joints}")
    given = points.new_zeros(len(joints), kmax, 3)
    for b, j in enumerate(joints):
        given[b, : len(j)] = j.to(points)
    shape_tokens = model.shape_tokenizer(points, normals)  # (B, L, d)
    ctx = _CachedContext(model, shape_tokens, 1, shape_tokens.shape[1] + kmax)
    skeletons = _autoregress(model, ctx, points, kmax, counts, 1.0, None, None, given=given)
    return [s.parents for s in skeletons]


def _autoregress(
    model,
    ctx,
    points: Tensor,
    max_joints: int,
    min_count: Tensor,
    temperature: float,
    pointer_temperature: float | None,
    generator: torch.Generator | None,
    given: Tensor | None = None,
) -> list[Skeleton]:
    """The generation loop for n = len(min_count) sequences; see the module docstring.

    points (n, L, 3): each sequence's input points (for the joint pointer). min_count (n,): the
    stop is not allowed before that many joints exist. given (n, K, 3): joints to use instead of
    sampling; a sequence then ends after exactly min_count joints.
    """
    n, device = len(min_count), min_count.device
    rows = torch.arange(n, device=device)
    width = model.config.width
    joints = torch.zeros(n, max_joints, 3, device=device, dtype=model.bos.dtype)
    parents = torch.full((n, max_joints), -1, dtype=torch.long, device=device)
    keys = joints.new_zeros(n, max_joints, width)  # outputs at T_k
    length = torch.zeros(n, dtype=torch.long, device=device)  # accepted joints per sequence
    alive = torch.ones(n, dtype=torch.bool, device=device)
    log_prob = joints.new_zeros(n)  # sum of log q over the choices made
    choices = joints.new_zeros(n)

    z = ctx.start()  # (n, d) = Z_0
    for k in range(max_joints):
        if given is None:
            allow_end = (k > 0) & (k >= min_count)  # the root is never the end
            j, pointer_log_prob, ended = model.sample_joint(
                z,
                ctx.shape,
                points,
                temperature,
                generator,
                pointer_temperature,
                allow_end,
            )  # (n, 3), (n,), (n,)
            if model.pointer is not None:
                log_prob += torch.where(alive, pointer_log_prob, 0.0)
                choices += alive.float()
            alive &= ~ended  # the pointer's "end": joint k is not part of the skeleton
        else:
            j = given[:, k]
            alive &= k < min_count  # a given skeleton ends after its own joints
        index = torch.full((1,), k, dtype=torch.long, device=device)
        if k == 0:
            parent = torch.full((n,), -1, dtype=torch.long, device=device)
        else:
            fused = model.fuse_tokens(z[:, None], j[:, None], index)  # (n, 1, d)
            logits = model.parent_logits(fused, keys[:, :k])[:, 0].float()  # (n, k + 1)
            logits[:, k] = logits[:, k].masked_fill(k < min_count, float("-inf"))  # no stop yet
            log_q = logits.log_softmax(-1)
            parent = log_q.argmax(-1)  # == k: "self", i.e. stop
            log_prob += torch.where(alive, log_q[rows, parent], 0.0)
            choices += alive.float()
            alive &= parent != k
        joints[:, k] = j
        parents[:, k] = parent
        length += alive.long()
        if k + 1 == max_joints or not alive.any():
            break
        parent_index = torch.where((parent < 0) | (parent == k), k, parent)  # root: itself
        parent_joint = torch.where((parent_index == k)[:, None], j, joints[rows, parent_index])
        token = model.skeleton_tokenizer(
            j[:, None], index[None].expand(n, 1), parent_joint[:, None], parent_index[:, None]
        )
        z = ctx.step(token)  # (n, d): output at T_k, the key of joint k and Z_{k+1}
        keys[:, k] = z

    scores = log_prob / choices.clamp(min=1)
    return [
        Skeleton(joints[i, : length[i]].clone(), parents[i, : length[i]].clone(), float(scores[i]))
        for i in range(n)
    ]
