"""The hybrid mask and the KV cache of rig_lightning/model/transformer.py."""

from __future__ import annotations

import torch

from rig_lightning.model.transformer import Transformer, decode_mask, hybrid_mask

from .model_helpers import random_batch

L, S, D = 10, 6, 32  # shape tokens, skeleton tokens (BOS included), width


def make_transformer() -> Transformer:
    torch.manual_seed(0)
    return Transformer(D, depth=2, heads=4, mlp_hidden=64).eval()


def test_hybrid_mask_layout():
    m = hybrid_mask(3, 2)
    expected = torch.tensor(
        [
            [1, 1, 1, 0, 0],
            [1, 1, 1, 0, 0],
            [1, 1, 1, 0, 0],
            [1, 1, 1, 1, 0],
            [1, 1, 1, 1, 1],
        ],
        dtype=torch.bool,
    )
    assert torch.equal(m, expected)
    assert torch.equal(decode_mask(3, 2), expected[3:])


def test_skeleton_tokens_never_change_shape_outputs_nor_earlier_tokens():
    tf = make_transformer()
    x = torch.randn(2, L + S, D)
    mask = hybrid_mask(L, S)
    with torch.no_grad():
        base = tf(x, mask)
        for k in range(S):
            changed = x.clone()
            changed[:, L + k] += torch.randn(2, D)
            out = tf(changed, mask)
            torch.testing.assert_close(out[:, : L + k], base[:, : L + k], rtol=0, atol=1e-6)
            assert (out[:, L + k] - base[:, L + k]).abs().max() > 1e-3


def test_model_encode_respects_the_mask(tiny):
    batch = random_batch(32, 8, [8, 8], seed=1)
    args = batch["points"], batch["normals"]
    with torch.no_grad():
        shape, out = tiny.encode(*args, batch["joints"], batch["parents"])
        for k in range(8):
            joints = batch["joints"].clone()
            joints[:, k] += 0.3
            shape2, out2 = tiny.encode(*args, joints, batch["parents"])
            torch.testing.assert_close(shape2, shape, rtol=0, atol=1e-6)
            # out[:, i] is the output just before T_i: contexts 0..k do not see joint k
            torch.testing.assert_close(out2[:, : k + 1], out[:, : k + 1], rtol=0, atol=1e-6)
            assert (out2[:, k + 1] - out[:, k + 1]).abs().max() > 1e-4


def test_prefill_and_decode_match_the_masked_forward():
    tf = make_transformer()
    x = torch.randn(3, L + S, D)
    with torch.no_grad():
        full = tf(x, hybrid_mask(L, S))
        # one prefill, then the skeleton tokens as one chunk
        caches = tf.new_caches(3, L + S, x)
        shape = tf.prefill(x[:, :L], caches)
        chunk = tf.decode(x[:, L:], caches)
        torch.testing.assert_close(torch.cat([shape, chunk], 1), full, rtol=0, atol=1e-5)
        # one prefill, then one token at a time
        caches = tf.new_caches(3, L + S, x)
        tf.prefill(x[:, :L], caches)
        steps = [tf.decode(x[:, L + i : L + i + 1], caches) for i in range(S)]
        torch.testing.assert_close(torch.cat(steps, 1), full[:, L:], rtol=0, atol=1e-5)
        assert caches[0].length == L + S


def test_query_tokens_see_only_the_prefix_and_leave_no_trace():
    tf = make_transformer()
    x = torch.randn(2, L, D)
    with torch.no_grad():
        caches = tf.new_caches(2, L + 1, x)
        shape = tf.prefill(x, caches)
        same = tf.attend_prefix(x, caches)  # queries equal to the shape tokens
        torch.testing.assert_close(same, shape, rtol=0, atol=1e-5)
        assert caches[0].length == L
        # a query's output does not depend on the other queries
        q = torch.randn(2, 5, D)
        together = tf.attend_prefix(q, caches)
        alone = torch.cat([tf.attend_prefix(q[:, i : i + 1], caches) for i in range(5)], 1)
        torch.testing.assert_close(together, alone, rtol=0, atol=1e-5)
