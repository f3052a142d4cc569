"""Procedural rigged assets for training: humanoids, quadrupeds, birds, marine creatures,
insects, serpents and articulated objects, with closed meshes and smooth ground-truth skins.

`generate_asset(seed, index)` draws one asset; `run_synth(out, num, seed)` writes a dataset of
them as WebDataset shards. See docs/synthetic_data.md.
"""

from .generate import CATEGORIES, generate_asset, run_synth

__all__ = ["CATEGORIES", "generate_asset", "run_synth"]
