"""Pre-LN transformer with the hybrid attention mask and a KV cache.

The token sequence is ``[H_1 .. H_L, BOS, T_1 .. T_S]``: L shape tokens, then skeleton tokens.
Shape tokens attend to all shape tokens only; skeleton tokens attend to all shape tokens and
causally to skeleton tokens. Since no shape token ever sees a skeleton token, the shape part is a
fixed prefix: `prefill` runs it once and stores every block's keys and values, and `decode` then
runs new skeleton tokens against that cache (gpt-fast style). `forward` is the plain, cache-free
pass over a whole sequence with an explicit mask.

Masks are boolean with True meaning "may attend", passed explicitly to
`scaled_dot_product_attention`: ``is_causal=True`` would align the causal diagonal to the top-left
corner, which is wrong as soon as queries are fewer than keys (decoding with a cache).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn


def hybrid_mask(num_shape: int, num_skeleton: int, device=None) -> Tensor:
    """(T, T) boolean mask, T = num_shape + num_skeleton, True where row may attend to column.

    Padded skeleton tokens sit at the end of the sequence, so causality already hides them from
    every real token; their own outputs are garbage that the losses mask out.
    """
    t = num_shape + num_skeleton
    row = torch.arange(t, device=device)[:, None]
    col = torch.arange(t, device=device)[None, :]
    to_shape = col < num_shape  # everybody sees the shape tokens
    causal = (row >= num_shape) & (col <= row)  # skeleton rows see skeleton columns up to themselves
    return to_shape | causal


def decode_mask(num_cached: int, num_new: int, device=None) -> Tensor:
    """(num_new, num_cached + num_new) mask for skeleton tokens appended after a cache.

    Everything already in the cache (shape tokens and earlier skeleton tokens) is visible; among
    the new tokens attention is causal.
    """
    row = torch.arange(num_new, device=device)[:, None]
    col = torch.arange(num_cached + num_new, device=device)[None, :]
    return col <= row + num_cached


class KVCache:
    """Preallocated keys and values of one block, filled left to right.

    Holds (B, H, max_len, D) buffers and the number of positions written so far. Not a module:
    a fresh cache is made for every generation or skinning call.
    """

    def __init__(self, batch: int, heads: int, max_len: int, head_dim: int, like: Tensor):
        self.k = like.new_empty(batch, heads, max_len, head_dim)  # only [:length] is ever read
        self.v = like.new_empty(batch, heads, max_len, head_dim)
        self.length = 0

    def append(self, k: Tensor, v: Tensor) -> tuple[Tensor, Tensor]:
        """Write (B, H, T, D) keys/values after the filled part; return all filled keys/values."""
        end = self.length + k.shape[2]
        self.k[:, :, self.length : end] = k
        self.v[:, :, self.length : end] = v
        self.length = end
        return self.k[:, :, :end], self.v[:, :, :end]

    def read(self) -> tuple[Tensor, Tensor]:
        """The filled keys and values, without writing anything."""
        return self.k[:, :, : self.length], self.v[:, :, : self.length]

    def repeat_interleave(self, repeats: int) -> None:
        """Repeat every batch entry `repeats` times (one prefill shared by several samples)."""
        self.k = self.k.repeat_interleave(repeats, dim=0)
        self.v = self.v.repeat_interleave(repeats, dim=0)


class Attention(nn.Module):
    def __init__(self, width: int, heads: int):
        super().__init__()
        self.heads = heads
        self.qkv = nn.Linear(width, 3 * width)
        self.proj = nn.Linear(width, width)

    def forward(self, x: Tensor, mask: Tensor | None, cache: KVCache | None, readonly: bool) -> Tensor:
        b, t, d = x.shape
        q, k, v = self.qkv(x).view(b, t, 3, self.heads, d // self.heads).permute(2, 0, 3, 1, 4)
        # q, k, v: (B, H, T, D)
        if cache is not None:
            # readonly: attend to what is cached, and leave no trace (query tokens for skinning)
            k, v = cache.read() if readonly else cache.append(k, v)
        y = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)  # (B, H, T, D)
        return self.proj(y.transpose(1, 2).reshape(b, t, d))


class Block(nn.Module):
    """Pre-LN block: x + attn(LN(x)), then x + MLP(LN(x)) with a GELU MLP."""

    def __init__(self, width: int, heads: int, mlp_hidden: int):
        super().__init__()
        self.ln1 = nn.LayerNorm(width)
        self.attn = Attention(width, heads)
        self.ln2 = nn.LayerNorm(width)
        self.mlp = nn.Sequential(nn.Linear(width, mlp_hidden), nn.GELU(), nn.Linear(mlp_hidden, width))

    def forward(
        self,
        x: Tensor,
        mask: Tensor | None = None,
        cache: KVCache | None = None,
        readonly: bool = False,
    ) -> Tensor:
        x = x + self.attn(self.ln1(x), mask, cache, readonly)
        return x + self.mlp(self.ln2(x))


class Transformer(nn.Module):
    """A stack of pre-LN blocks and a final LayerNorm; every method returns normalised outputs."""

    def __init__(self, width: int, depth: int, heads: int, mlp_hidden: int):
        super().__init__()
        self.heads = heads
        self.blocks = nn.ModuleList(Block(width, heads, mlp_hidden) for _ in range(depth))
        self.ln_f = nn.LayerNorm(width)

    def forward(self, x: Tensor, mask: Tensor) -> Tensor:
        """Cache-free pass over a whole (B, T, d) sequence with a (T, T) mask."""
        for block in self.blocks:
            x = block(x, mask)
        return self.ln_f(x)

    def new_caches(self, batch: int, max_len: int, like: Tensor) -> list[KVCache]:
        """Empty caches (one per block) for `batch` sequences of at most `max_len` tokens."""
        head_dim = like.shape[-1] // self.heads
        return [KVCache(batch, self.heads, max_len, head_dim, like) for _ in self.blocks]

    def prefill(self, x: Tensor, caches: list[KVCache]) -> Tensor:
        """Run the (B, L, d) shape tokens (full attention among themselves) and cache them."""
        for block, cache in zip(self.blocks, caches):
            x = block(x, None, cache)
        return self.ln_f(x)

    def decode(self, x: Tensor, caches: list[KVCache]) -> Tensor:
        """Append (B, S, d) skeleton tokens after the cached ones: they see the whole cache and
        each other causally."""
        # one new token sees the whole cache: no mask (the explicit all-True mask costs ~20%
        # of the attention time of a decode step on a CPU)
        mask = None if x.shape[1] == 1 else decode_mask(caches[0].length, x.shape[1], x.device)
        for block, cache in zip(self.blocks, caches):
            x = block(x, mask, cache)
        return self.ln_f(x)

    def attend_prefix(self, x: Tensor, caches: list[KVCache]) -> Tensor:
        """Run (B, Q, d) query tokens that attend to the cached tokens only and are cached by
        nobody. Called right after `prefill`, a query token equal to a shape token gets exactly
        that shape token's output."""
        for block, cache in zip(self.blocks, caches):
            x = block(x, None, cache, readonly=True)
        return self.ln_f(x)
