"""RigAnything: autoregressive skeleton generation and skinning for any shape.

Sequence and indexing (0-based joints k = 0..K-1 in BFS order, joint 0 is the root):

    tokens   H_1 .. H_L   BOS   T_0   T_1  ...  T_{K-1}
    outputs  shape feats  Z_0   Z_1   Z_2  ...  Z_K

- Z_k (the transformer output just before T_k) is the context for joint k: the joint head
  samples j_k from it, the fusing module F(Z_k, E(j_k), pos(k)) gives Z'_k, and the connectivity
  module C scores Z'_k against the candidate parents.
- The output at T_i (= Z_{i+1}) is also joint i's skeleton feature ("key"): the candidates for
  joint k's parent are the keys of joints i < k, and the skinning module G scores every shape
  feature against every key.
- Joint pointer (`joint_pointer`, off in the paper preset): Z_k first chooses one of the L input
  points, or "end" (`JointPointer`); the joint head then models j_k minus the chosen point, from
  Z_k and the point's shape feature, and an end step's joint is `END_JOINT` itself.
- End of skeleton: after the last joint, step K is supervised too. Its joint target is
  `END_JOINT`, a point outside the box of every shape, and its connectivity target is "self",
  the extra candidate whose key is the learned `stop_key`: a joint whose parent is itself ends
  the sequence. The root (step 0) makes no connectivity choice. (An end target at the origin,
  the box centre, collides with real joints: 73% of synthetic shapes have a joint within 0.1 of
  it, and the generated skeletons stopped early; docs/learning_speed.md.)

Inputs are in the model input frame = the metric frame (docs/contracts.md): the shape's bounding
box is centred at the origin with longest side 1. Outputs (joints) are in the same frame.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from . import generation
from .config import RigAnythingConfig
from .diffusion import DiffusionJointHead
from .generation import Skeleton
from .heads import JointPointer, L2JointHead, PairScorer
from .layers import mlp
from .tokenizers import ShapeTokenizer, SkeletonTokenizer
from .transformer import Transformer, hybrid_mask

END_JOINT = (0.75, 0.75, 0.75)  # joint target of the end step; shapes lie in [-0.5, 0.5]^3
_MASKED = -1e4  # logit of a masked candidate: softmax gives it exactly 0 in float32
_QUERY_CHUNK = 4096  # query tokens per transformer pass in `skinning` (bounds memory)
_PAIR_BUDGET = 1 << 25  # elements of the (B, Q, K, hidden) tensor of one skinning chunk


class RigAnything(nn.Module):
    """The RigAnything network (a plain `nn.Module`); see the module docstring for the layout."""

    def __init__(self, config: RigAnythingConfig):
        super().__init__()
        self.config = c = config
        self.shape_tokenizer = ShapeTokenizer(
            c.width, c.tokenizer_hidden, c.use_normals, c.fourier_frequencies
        )
        self.skeleton_tokenizer = SkeletonTokenizer(
            c.width, c.tokenizer_hidden, c.max_joints, c.fourier_frequencies
        )
        self.bos = nn.Parameter(torch.zeros(c.width))
        self.transformer = Transformer(c.width, c.depth, c.heads, c.mlp_hidden)
        if c.joint_head == "diffusion":
            self.joint_head = DiffusionJointHead(
                c.width,
                c.head_width,
                c.head_depth,
                c.joint_scale,
                c.diffusion_steps,
                c.sampling_steps,
                c.diffusion_batch_mul,
                c.diffusion_target,
            )
        else:
            self.joint_head = L2JointHead(c.width, c.head_width, c.head_depth, c.joint_scale)
        self.pointer = JointPointer(c.width) if c.joint_pointer else None
        self.fuse = mlp(3 * c.width, c.fuse_hidden, c.width)  # F
        self.connect = PairScorer(c.width, c.pair_hidden)  # C
        self.stop_key = nn.Parameter(torch.zeros(c.width))  # key of the "self" (stop) candidate
        self.skin = PairScorer(c.width, c.pair_hidden)  # G
        self._init_weights()

    @classmethod
    def from_preset(cls, name: str, **overrides) -> RigAnything:
        """Build the named preset (``"paper"``, ``"small"``, ``"tiny"``), fields overridden."""
        return cls(RigAnythingConfig.from_preset(name, **overrides))

    def _init_weights(self) -> None:
        """The one place weights are initialised (DiT style): Xavier-uniform linear layers with
        zero bias, N(0, 0.02) embeddings and learned tokens, then AdaLN-Zero for the diffusion
        head (its modulation and output layers start at zero) last, so nothing undoes it."""
        for module in self.modules():
            if isinstance(module, nn.Linear):
                nn.init.xavier_uniform_(module.weight)
                if module.bias is not None:
                    nn.init.zeros_(module.bias)
            elif isinstance(module, nn.Embedding):
                nn.init.normal_(module.weight, std=0.02)
        nn.init.normal_(self.bos, std=0.02)
        nn.init.normal_(self.stop_key, std=0.02)
        if self.pointer is not None:
            nn.init.normal_(self.pointer.end_key, std=0.02)
        if isinstance(self.joint_head, DiffusionJointHead):
            for layer in self.joint_head.zero_init_layers():
                nn.init.zeros_(layer.weight)
                nn.init.zeros_(layer.bias)

    # ----------------------------------------------------------------------------------------
    # pieces shared by training, generation and skinning

    def encode(
        self, points: Tensor, normals: Tensor | None, joints: Tensor, parents: Tensor
    ) -> tuple[Tensor, Tensor]:
        """Teacher-forced pass: (B, L, 3) points/normals and (B, S, 3) joints with (B, S) parents
        -> shape features (B, L, d) and skeleton outputs (B, S + 1, d) (Z_0 .. Z_S)."""
        shape = self.shape_tokenizer(points, normals)  # (B, L, d)
        skeleton = self.skeleton_tokenizer.tokenize(joints, parents)  # (B, S, d)
        x = torch.cat([shape, self.bos.expand(len(shape), 1, -1), skeleton], dim=1)
        out = self.transformer(x, hybrid_mask(shape.shape[1], skeleton.shape[1] + 1, x.device))
        return out[:, : shape.shape[1]], out[:, shape.shape[1] :]

    def fuse_tokens(self, context: Tensor, joints: Tensor, index: Tensor) -> Tensor:
        """Z'_k = F(Z_k, E(j_k), pos(k)): (B, N, d) contexts, (B, N, 3) joints, (N,) indices."""
        tok = self.skeleton_tokenizer
        pos = tok.pos(index).expand_as(context)
        return self.fuse(torch.cat([context, tok.embed_joint(joints), pos], dim=-1))

    def sample_joint(
        self,
        context: Tensor,
        shape: Tensor | None,
        points: Tensor,
        temperature: float,
        generator: torch.Generator | None,
        pointer_temperature: float | None = None,
        allow_end: Tensor | bool = True,
    ) -> tuple[Tensor, Tensor, Tensor]:
        """One joint (n, 3) per (n, d) context, given the (n, L, d) shape features and (n, L, 3)
        points of its sequence (the features may be None without a joint pointer); the (n,)
        log-probability of the pointer's choice under the model (its logits at temperature 1,
        "end" masked where not allowed; zeros without a pointer), for the skeleton's score; and
        the (n,) bool "end" flags: the pointer chose "end", so the skeleton stops here.

        `allow_end` (bool or (n,) bool) says where "end" may be chosen: generation forbids it at
        the root and before `min_joints`. With a pointer, random numbers in order: the choice of
        point (n draws), then the joint head's. `temperature` scales the diffusion noise;
        `pointer_temperature` (None: the same) divides the pointer's logits (0: the most likely
        candidate).
        """
        if self.pointer is None:  # the head's sample is the joint itself; only connectivity stops
            joint = self.joint_head.sample(context, temperature, generator)
            never = torch.zeros(len(joint), dtype=torch.bool, device=joint.device)
            return joint, joint.new_zeros(len(joint)), never
        rows = torch.arange(len(context), device=context.device)
        num_points = points.shape[1]
        logits = self.pointer.logits(context[:, None], shape)[:, 0]  # (n, L + 1)
        allow_end = torch.as_tensor(allow_end, device=logits.device).expand(len(logits))
        logits[:, num_points] = logits[:, num_points].masked_fill(~allow_end, float("-inf"))
        pointer_temperature = temperature if pointer_temperature is None else pointer_temperature
        if pointer_temperature > 0:
            probs = (logits / pointer_temperature).softmax(-1)
            choice = torch.multinomial(probs, 1, generator=generator)[:, 0]  # (n,)
        else:
            choice = logits.argmax(-1)
        ended = choice == num_points
        point = choice.clamp(max=num_points - 1)  # "end" (index L) reads the last point
        context = self.pointer.conditioned(context, shape[rows, point])
        joint = points[rows, point] + self.joint_head.sample(context, temperature, generator)
        end = joint.new_tensor(END_JOINT).expand_as(joint)
        log_prob = logits.float().log_softmax(-1)[rows, choice]
        return torch.where(ended[:, None], end, joint), log_prob, ended

    def parent_logits(self, fused: Tensor, keys: Tensor) -> Tensor:
        """(B, N, d) fused contexts, (B, M, d) joint keys -> (B, N, M + 1) logits; the last
        column is "self" (stop)."""
        stop = self.stop_key.expand(len(fused), 1, -1)
        return self.connect(fused, torch.cat([keys, stop], dim=1))

    # ----------------------------------------------------------------------------------------
    # training

    def forward(
        self,
        points: Tensor,
        normals: Tensor | None,
        joints: Tensor,
        parents: Tensor,
        num_joints: Tensor,
        skin_targets: Tensor,
    ) -> dict[str, Tensor]:
        """Teacher-forced losses for a batch (docs/contracts.md): points, normals (B, L, 3);
        joints (B, J, 3) zero padded; parents (B, J) (-1: root, padding); num_joints (B,);
        skin_targets (B, L, J) GT weights. Returns ``joint`` (eps- or v-MSE, or MSE for the l2 head), ``pointer``
        (with a joint pointer only: its cross-entropy), ``connect`` (BCE on the candidate
        softmax, summed over candidates, averaged over steps), ``skinning`` (weighted
        cross-entropy averaged over points) and their sum ``loss``.

        The batch is cut to its longest skeleton first (padding beyond it plays no role). In
        training mode with `prefix_noise`, the skeleton tokens see the joints plus Gaussian noise.
        """
        kmax = int(num_joints.max())
        joints, parents, skin_targets = joints[:, :kmax], parents[:, :kmax], skin_targets[..., :kmax]
        seen = joints  # what the skeleton tokens see; every target below is the exact joint
        if self.training and self.config.prefix_noise > 0:
            # generation feeds the network its own inexact joints, teacher forcing exact ones
            seen = joints + self.config.prefix_noise * torch.randn_like(joints)
        shape, out = self.encode(points, normals, seen, parents)  # (B, L, d), (B, kmax+1, d)
        keys = out[:, 1:]  # (B, kmax, d): the output at T_i is joint i's key

        steps = torch.arange(kmax + 1, device=out.device)  # context index k of out[:, k]
        count = num_joints[:, None]
        has_target = steps <= count  # (B, kmax+1): K real joints and the end step
        real = steps < count
        # joint k for k < K; the end step's target is END_JOINT
        end = joints.new_tensor(END_JOINT)
        target = torch.where(real[..., None], F.pad(joints, (0, 0, 0, 1)), end)
        if self.pointer is None:
            joint_loss = self.joint_head.loss(out[has_target], target[has_target])
            pointer_loss = None
        else:
            joint_loss, pointer_loss = self._pointer_losses(out, shape, points, target, real, has_target)

        # connectivity: candidates i < k, plus "self" (column kmax) always
        logits = self.parent_logits(self.fuse_tokens(out, target, steps), keys)  # (B, kmax+1, kmax+1)
        cand = (steps[None, :] < steps[:, None]) | (steps[None, :] == kmax)  # (k, i)
        decides = has_target & (steps >= 1)  # the root makes no choice
        label = torch.where(real & decides, F.pad(parents, (0, 1)), kmax)  # self at the end step
        logits = logits.float().masked_fill(~cand, _MASKED)
        log_q = logits.log_softmax(-1)
        y = F.one_hot(label, kmax + 1).float()
        # BCE on the softmax probabilities (the paper's loss); q clamped so log(1 - q) is finite
        bce = -(y * log_q + (1 - y) * torch.log1p(-log_q.exp().clamp(max=1 - 1e-6)))
        connect_loss = (bce * cand).sum(-1)[decides].mean()

        # skinning: softmax over the shape's own joints, cross-entropy weighted by GT weights
        skin_logits = self.skin(shape, keys).float()  # (B, L, kmax)
        skin_logits = skin_logits.masked_fill(~real[:, None, :kmax], _MASKED)
        skin_loss = -(skin_targets.float() * skin_logits.log_softmax(-1)).sum(-1).mean()

        losses = {"joint": joint_loss, "connect": connect_loss, "skinning": skin_loss}
        if pointer_loss is not None:
            losses["pointer"] = pointer_loss
        return {**losses, "loss": sum(losses.values())}

    def _pointer_losses(
        self, out: Tensor, shape: Tensor, points: Tensor, target: Tensor, real: Tensor, has_target: Tensor
    ) -> tuple[Tensor, Tensor]:
        """The joint head's loss and the pointer's, for (B, S, d) contexts with (B, S, 3)
        targets, `real` (B, S) marking joints and `has_target` (B, S) joints and end steps.

        The pointer learns its target distribution (cross-entropy, averaged over steps). The
        joint head learns each real joint's offset from a point drawn from that distribution,
        in the context conditioned on that point: at sampling time the drawn point can be any
        of the nearly equally near ones, so the head is taught from each of them.
        """
        wanted = self.pointer.target(target, real, points)  # (B, S, L + 1)
        log_q = self.pointer.logits(out, shape).log_softmax(-1)
        pointer_loss = -(wanted * log_q).sum(-1)[has_target].mean()
        row = real.nonzero()[:, 0]  # (N,): the batch row of every real step
        point = torch.multinomial(wanted[real][:, :-1], 1)[:, 0]  # (N,)
        context = self.pointer.conditioned(out[real], shape[row, point])
        return self.joint_head.loss(context, target[real] - points[row, point]), pointer_loss

    # ----------------------------------------------------------------------------------------
    # inference

    def generate(
        self,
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
        """Sample one skeleton per shape from (B, L, 3) points and normals (model input frame).

        See `generation.generate` for the rules (stop, min/max joints, best of `num_samples`,
        the temperatures).
        """
        return generation.generate(
            self,
            points,
            normals,
            max_joints=max_joints,
            min_joints=min_joints,
            temperature=temperature,
            pointer_temperature=pointer_temperature,
            num_samples=num_samples,
            generator=generator,
            use_kv_cache=use_kv_cache,
            return_all=return_all,
        )

    def predict_parents(self, points: Tensor, normals: Tensor | None, joints: list[Tensor]) -> list[Tensor]:
        """Parents (B tensors (K_b,), -1 for the root) for B given (K_b, 3) joint sets in BFS
        order: connectivity with GT joints. See `generation.predict_parents`."""
        return generation.predict_parents(self, points, normals, joints)

    @torch.no_grad()
    def skin_weights(
        self,
        points: Tensor,
        normals: Tensor | None,
        skeletons: list[Skeleton],
        query: Tensor | list[Tensor] | None = None,
        query_normals: Tensor | list[Tensor] | None = None,
    ) -> list[Tensor]:
        """Skin weights of `query` points (default: the input points) over each skeleton's joints.

        points, normals: (B, L, 3); skeletons: B skeletons; query, query_normals: (B, Q, 3) or B
        tensors (Q_b, 3) (e.g. mesh vertices and vertex normals), in the model input frame.
        Returns B tensors (Q_b, K_b), rows non-negative and summing to 1.

        Query points become query tokens: tokenized like shape tokens and run through the
        transformer attending to the L shape tokens only, seen by no other token. A query equal
        to an input point therefore gets exactly that point's shape feature, and any other point
        gets the feature the network would give it as a surface sample of this shape.
        """
        batch = len(skeletons)
        counts = [len(s.joints) for s in skeletons]
        kmax = max(counts)
        joints = points.new_zeros(batch, kmax, 3)
        parents = torch.full((batch, kmax), -1, dtype=torch.long, device=points.device)
        for b, s in enumerate(skeletons):
            joints[b, : counts[b]] = s.joints.to(points)
            parents[b, : counts[b]] = s.parents.to(points.device)

        shape_tokens = self.shape_tokenizer(points, normals)  # (B, L, d)
        caches = self.transformer.new_caches(batch, shape_tokens.shape[1] + kmax + 1, shape_tokens)
        feats = self.transformer.prefill(shape_tokens, caches)  # (B, L, d)
        sizes = [points.shape[1]] * batch
        if query is not None:
            # query tokens must run while the cache holds the shape tokens alone
            sizes = [len(q) for q in query]
            q_points = nn.utils.rnn.pad_sequence(list(query), batch_first=True).to(points)
            q_normals = None
            if self.config.use_normals:
                q_normals = nn.utils.rnn.pad_sequence(list(query_normals), batch_first=True)
                q_normals = q_normals.to(points)
            q_tokens = self.shape_tokenizer(q_points, q_normals)  # (B, Q, d)
            feats = torch.cat(
                [
                    self.transformer.attend_prefix(q_tokens[:, i : i + _QUERY_CHUNK], caches)
                    for i in range(0, q_tokens.shape[1], _QUERY_CHUNK)
                ],
                dim=1,
            )  # (B, Q, d)
        skeleton_tokens = self.skeleton_tokenizer.tokenize(joints, parents)  # (B, kmax, d)
        bos = self.bos.expand(batch, 1, -1).to(shape_tokens)
        keys = self.transformer.decode(torch.cat([bos, skeleton_tokens], dim=1), caches)[:, 1:]

        chunk = max(1, _PAIR_BUDGET // (batch * kmax * self.config.pair_hidden))
        logits = torch.cat(
            [self.skin(feats[:, i : i + chunk], keys) for i in range(0, feats.shape[1], chunk)],
            dim=1,
        )  # (B, Q, kmax)
        own = torch.arange(kmax, device=points.device)[None] < torch.tensor(counts)[:, None]
        weights = logits.float().masked_fill(~own[:, None].to(points.device), _MASKED).softmax(-1)
        return [weights[b, : sizes[b], : counts[b]] for b in range(batch)]
