"""`rig-data stats` (data_tools.stats): counts against hand-made shards, broken shards reported."""

from __future__ import annotations

import io
import json
import sys

import numpy as np
import pytest
import webdataset as wds
from PIL import Image

from data_tools.__main__ import main
from data_tools.stats import collect_stats, run_stats
from rig_lightning.io.shards import Asset, DatasetWriter, encode_sample
from rig_lightning.rig import Rig

# (category, joints, vertices) of the assets in shard a and shard b
SHARD_A = [("humanoid", 3, 10), ("humanoid", 5, 12), ("marine", 2, 10)]
SHARD_B = [("humanoid", 5, 20), ("serpent", 7, 10), ("serpent", 3, 14)]


def make_asset(key: str, category: str, num_joints: int, num_vertices: int) -> Asset:
    """A small valid asset: a joint chain, vertices skinned one-hot, a fan of V - 2 faces."""
    rng = np.random.default_rng(num_vertices)
    weights = np.eye(num_joints, dtype=np.float32)[rng.integers(0, num_joints, num_vertices)]
    rig = Rig(
        rng.normal(size=(num_joints, 3)),
        np.arange(num_joints) - 1,
        [f"j{k}" for k in range(num_joints)],
        weights,
    )
    faces = np.stack(
        [np.zeros(num_vertices - 2), np.arange(1, num_vertices - 1), np.arange(2, num_vertices)], 1
    )
    return Asset(key, rng.normal(size=(num_vertices, 3)), faces.astype(np.int32), rig, category=category)


def write_shard(path, specs, prefix: str) -> None:
    with wds.TarWriter(str(path)) as writer:
        for i, spec in enumerate(specs):
            writer.write(encode_sample(make_asset(f"{prefix}{i}", *spec)))


@pytest.fixture()
def shards(tmp_path):
    write_shard(tmp_path / "part-a.tar", SHARD_A, "a")
    write_shard(tmp_path / "part-b.tar", SHARD_B, "b")
    return tmp_path


def test_counts_match_the_shards(shards):
    stats = collect_stats(str(shards / "part-{a,b}.tar"))
    assert stats["num_shards"] == 2 and stats["num_samples"] == 6 and stats["broken"] == []
    assert stats["categories"] == {"humanoid": 3, "marine": 1, "serpent": 2}
    # joints 3, 5, 2, 5, 7, 3
    assert stats["joints"] == {"min": 2, "max": 7, "mean": pytest.approx(25 / 6), "median": 4.0}
    assert stats["joint_count_histogram"] == {2: 1, 3: 2, 5: 2, 7: 1}
    assert stats["joints_by_category"]["serpent"] == {"min": 3, "max": 7, "mean": 5.0, "median": 5.0}
    # vertices 10, 12, 10, 20, 10, 14; faces two fewer each
    assert stats["vertices"] == {"min": 10, "max": 20, "mean": pytest.approx(76 / 6), "median": 11.0}
    assert stats["faces"]["min"] == 8 and stats["faces"]["max"] == 18


def test_a_dataset_directory_counts_all_its_splits(tmp_path):
    with DatasetWriter(tmp_path / "data", shard_size=2) as writer:
        for i, spec in enumerate(SHARD_A + SHARD_B):
            writer.write(make_asset(f"asset{i}", *spec))
    stats = collect_stats(str(tmp_path / "data"))
    assert stats["num_samples"] == 6 and stats["categories"] == {"humanoid": 3, "marine": 1, "serpent": 2}
    assert stats["num_shards"] == len(list((tmp_path / "data").glob("*.tar")))


def test_run_stats_writes_json_and_both_charts(shards, tmp_path):
    out = tmp_path / "stats"
    stats = run_stats(str(shards / "part-{a,b}.tar"), out)
    written = json.loads((out / "stats.json").read_text())
    assert written["categories"] == stats["categories"] and written["joint_count_histogram"] == {
        "2": 1,
        "3": 2,
        "5": 2,
        "7": 1,
    }
    for name in ("categories.png", "joint_counts.png"):
        with Image.open(out / name) as image:
            assert image.format == "PNG" and image.width >= 300 and image.height >= 200
            # not a blank canvas: the bars are drawn in colour
            assert len(set(image.convert("RGB").getdata())) > 10


def test_broken_shards_and_samples_are_reported_not_fatal(shards, tmp_path, capsys):
    good = (shards / "part-a.tar").read_bytes()
    (shards / "truncated.tar").write_bytes(good[:700])  # cut inside the first sample
    (shards / "garbage.tar").write_bytes(b"not a tar file " * 100)
    sample = encode_sample(make_asset("bad0", "avian", 4, 10))
    with wds.TarWriter(str(shards / "bad-sample.tar")) as writer:
        writer.write({**sample, "rig.npz": b"garbage"})
        writer.write(encode_sample(make_asset("bad1", "avian", 4, 10)))
    names = ["part-a", "truncated", "garbage", "bad-sample", "missing"]
    url = "::".join(str(shards / f"{name}.tar") for name in names)

    out = tmp_path / "stats"
    assert main(["stats", url, "--out", str(out)]) == 0
    stats = json.loads((out / "stats.json").read_text())
    assert stats["num_shards"] == 5 and stats["num_samples"] == 4  # part-a's 3 and bad1
    assert stats["categories"] == {"avian": 1, "humanoid": 2, "marine": 1}
    broken = stats["broken"]
    assert len(broken) == 4
    assert broken[0].startswith(str(shards / "truncated.tar") + ": unreadable shard")
    assert broken[1].startswith(str(shards / "garbage.tar") + ": unreadable shard")
    assert broken[2].startswith(
        f"{shards / 'bad-sample.tar'}: sample bad0: field rig.npz is not a readable .npz"
    )
    assert broken[3] == f"{shards / 'missing.tar'}: unreadable shard (No such file or directory)"
    assert capsys.readouterr().err.count("skipped: ") == 4
    assert (out / "categories.png").is_file() and (out / "joint_counts.png").is_file()


class Terminal(io.StringIO):
    """A stderr that says it is a terminal, where tqdm draws its bar."""

    def isatty(self) -> bool:
        return True


def test_a_terminal_gets_a_progress_bar_over_the_shards(shards, monkeypatch):
    monkeypatch.setattr(sys, "stderr", Terminal())
    stats = collect_stats(str(shards / "part-{a,b}.tar"))
    text = sys.stderr.getvalue()
    assert "stats: 100%" in text and "| 2/2 [" in text
    assert stats["num_samples"] == 6 and stats["categories"] == {"humanoid": 3, "marine": 1, "serpent": 2}


def test_no_bar_when_stderr_is_not_a_terminal(shards, capsys):
    collect_stats(str(shards / "part-{a,b}.tar"))
    assert capsys.readouterr().err == ""
