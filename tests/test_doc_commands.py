"""The command lines of README.md and docs/ agree with what the commands do: the data a config
reads is the folder the README's `rig-data` lines write, a `rig-data stats` shard range is the one
`rig-data synth` writes, and a resume line repeats the budget its run was started with (else
`fit --ckpt_path` refuses it; docs/training.md, "Resuming")."""

from __future__ import annotations

import math
import re
import shlex
from collections import Counter
from pathlib import Path

import pytest
import yaml

from rig_lightning.cli import SCHEDULE_FLAGS
from rig_lightning.io.shards import split_of

REPO = Path(__file__).resolve().parents[1]
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
BUDGET_FLAGS = tuple(f"--{flag}" for flag in SCHEDULE_FLAGS.values())


def commands(path: Path) -> list[list[str]]:
    """The shell commands of a Markdown file's ```bash blocks, as argument lists (comments and
    line continuations resolved)."""
    found = []
    for block in re.findall(r"```bash\n(.*?)```", path.read_text(), flags=re.DOTALL):
        for line in block.replace("\\\n", " ").splitlines():
            lexer = shlex.shlex(line, posix=True, punctuation_chars=";&|()")  # quotes keep their `;`
            lexer.whitespace_split, words = True, []
            for token in lexer:  # `a && (b || c)`: a, b and c
                if token.strip(";&|()"):
                    words.append(token)
                elif words:
                    found.append(words)
                    words = []
            if words:
                found.append(words)
    return found


def option(words: list[str], name: str) -> str | None:
    """The value of `--name V` or `--name=V` (the last one given)."""
    value = None
    for index, word in enumerate(words):
        if word == name and index + 1 < len(words):
            value = words[index + 1]
        elif word.startswith(name + "="):
            value = word.split("=", 1)[1]
    return value


def synth_train_shards(words: list[str]) -> int:
    """How many train shards `rig-data synth` writes (rig_lightning.io.shards.split_of)."""
    num, seed = int(option(words, "--num")), int(option(words, "--seed") or 0)
    shard_size = int(option(words, "--shard-size") or 256)
    counts = Counter(split_of(f"synth_{seed}_{index:06d}") for index in range(num))
    return math.ceil(counts["train"] / shard_size)


def config_data(config: Path) -> set[str]:
    """The dataset folders an experiment config reads (its `data:` section or group file)."""
    data = yaml.safe_load(config.read_text()).get("data")
    if isinstance(data, str):
        data = yaml.safe_load((config.parent / data).read_text())["data"]
    folders = set()
    for split in ("train", "val", "test"):
        value = data.get(split)
        folders |= set(value if isinstance(value, list) else [value] if value else [])
    return folders


@pytest.mark.parametrize("doc", DOCS, ids=lambda path: path.name)
def test_stats_ranges_are_the_shards_synth_writes(doc):
    written = {
        option(words, "--out"): synth_train_shards(words)
        for words in commands(doc)
        if words[:2] == ["rig-data", "synth"]
    }
    for words in commands(doc):
        if words[:2] == ["rig-data", "stats"]:
            match = re.fullmatch(r"(.+)/train-\{000000\.\.(\d{6})\}\.tar", words[2])
            if match and match.group(1) in written:
                assert int(match.group(2)) + 1 == written[match.group(1)], " ".join(words)


def test_the_readme_writes_the_data_its_configs_read():
    readme = commands(REPO / "README.md")
    written = {
        option(words, "--out")
        for words in readme
        if words[:2] in (["rig-data", "synth"], ["rig-data", "convert"])
    }
    for words in readme:
        if words[:1] == ["rig-lightning"] and words[1] in ("fit", "validate", "test", "predict"):
            assert config_data(REPO / option(words[:4], "--config")) <= written, " ".join(words)


@pytest.mark.parametrize("doc", DOCS, ids=lambda path: path.name)
def test_resume_lines_repeat_the_budget_of_their_run(doc):
    started: dict[str, dict[str, str | None]] = {}  # first config -> budget of the last fresh fit
    for words in commands(doc):
        if words[:2] != ["rig-lightning", "fit"] or "--print_config" in words:
            continue
        config = option(words[:4], "--config")
        budget = {flag: option(words, flag) for flag in BUDGET_FLAGS}
        if option(words, "--ckpt_path") is None:
            started[config] = budget
        elif config in started and option(words, "--change_budget") != "true":
            assert budget == started[config], " ".join(words)
