"""Turn the data config (dataset directories, shard URLs) into lists of shard URLs.

A dataset spec is one string:

- a dataset directory written by `DatasetWriter` (with `index.json`): the shards of the split
  asked for (without an index, the directory's `{split}-*.tar` files);
- a WebDataset URL: a path, a brace pattern (`data/train-{000000..000031}.tar`), several of
  those joined by `::`, a `pipe:` command, or a remote URL (`http://...`, `s3://...`);
- a glob pattern (`data/*/train-*.tar`), for convenience.

Local paths are checked here, so that a typo fails at set-up with a message naming the path
instead of as an empty stream inside a worker. Remote URLs and `pipe:` commands are passed
through unchecked (never build `pipe:` URLs from untrusted input: they run a shell command).
"""

from __future__ import annotations

import glob
import json
import os
from pathlib import Path
from urllib.parse import urlparse

from webdataset.shardlists import expand_urls

from rig_lightning.data.streams import DataError


def is_local(url: str) -> bool:
    """True for plain file paths; False for `pipe:` commands and URLs with a scheme."""
    return urlparse(url).scheme == ""


def _expand_local(url: str) -> list[str]:
    path = os.path.expanduser(url)
    if glob.has_magic(path):
        matches = sorted(glob.glob(path))
        if not matches:
            raise FileNotFoundError(f"shard pattern {url!r} matches no file")
        return matches
    if not os.path.isfile(path):
        raise FileNotFoundError(f"shard {url!r} does not exist")
    return [path]


def dataset_shards(directory: str | Path, split: str) -> list[str]:
    """Shard paths of `split` in a dataset directory (from its index.json, else by name)."""
    directory = Path(directory).expanduser()
    index_path = directory / "index.json"
    if index_path.is_file():
        try:
            index = json.loads(index_path.read_text())
        except ValueError as error:  # JSONDecodeError, or bytes that are no text
            raise DataError(f"{index_path}: not readable JSON ({error})") from None
        names = index.get("splits", {}).get(split, {}).get("shards", [])
        shards = [str(directory / name) for name in names]
        missing = [shard for shard in shards if not os.path.isfile(shard)]
        if missing:
            raise FileNotFoundError(f"{index_path} lists {len(missing)} missing shards, e.g. {missing[0]}")
    else:
        shards = sorted(glob.glob(str(directory / f"{split}-*.tar")))
    if not shards:
        raise FileNotFoundError(f"dataset directory {str(directory)!r} has no {split!r} shards")
    return shards


def resolve_urls(spec: str, split: str) -> list[str]:
    """The shard URLs of one dataset spec (see the module docstring) for `split`.

    Raises FileNotFoundError when a local path, pattern or directory matches no shard.
    """
    if is_local(spec) and os.path.isdir(os.path.expanduser(spec)):
        return dataset_shards(spec, split)
    urls: list[str] = []
    for url in expand_urls(spec):  # WebDataset's own expansion: `::`, braces, ${WDS_...}
        urls.extend(_expand_local(url) if is_local(url) else [url])
    if not urls:
        raise FileNotFoundError(f"{split} data {spec!r} names no shard")
    return urls


def resolve_datasets(specs: str | list[str], split: str) -> list[list[str]]:
    """One URL list per dataset: a list of specs is several datasets (mixed or concatenated)."""
    specs = [specs] if isinstance(specs, str) else list(specs)
    if not specs:
        raise ValueError(f"no {split} data given")
    return [resolve_urls(spec, split) for spec in specs]
