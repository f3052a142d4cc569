"""reports/skin_baseline_check.py: the nearest-bone baseline against blended ground truth, by hand."""

from __future__ import annotations

import numpy as np
import pytest

from rig_lightning.io.shards import Asset, DatasetWriter
from rig_lightning.rig import Rig
from tests.reports.report_data import BAR_JOINTS, BAR_PARENTS, bar_asset
from tests.scripts import script_module

check = script_module("reports", "skin_baseline_check")


def test_shape_stats_count_each_kind_of_miss_and_the_one_hot_floor():
    # nearest bone gives these bar vertices joints 0, 0, 1, 1, 2 (the last past the leaf's tip)
    x = np.array([-0.75, -0.25, 0.25, 0.75, 1.2, 0.5])
    vertices = np.stack([x, np.full(6, 0.1), np.zeros(6)], axis=1)
    gt = np.array(
        [
            [1.0, 0, 0],  # agrees
            [0.4, 0.6, 0],  # GT heaviest 1, a child of the predicted 0
            [0.6, 0.4, 0],  # GT heaviest 0, the parent of the predicted 1
            [0, 1, 0],  # agrees
            [0, 1, 0],  # the leaf predicted, which the GT weights nowhere; GT its parent
            [0, 0, 0],  # no valid GT: not scored
        ],
        np.float32,
    )
    row = check.shape_stats(vertices, BAR_JOINTS, BAR_PARENTS, gt)
    assert row["argmax_agree"] == pytest.approx(2 / 5)
    assert row["gt_is_parent"] == pytest.approx(2 / 5)
    assert row["gt_is_child"] == pytest.approx(1 / 5)
    assert row["unweighted"] == pytest.approx(1 / 5)
    assert row["gt_max_weight"] == pytest.approx((1 + 0.6 + 0.6 + 1 + 1) / 5)
    # per vertex L1: nearest bone 0, 1.2, 1.2, 0, 2; the GT's own one-hot 0, 0.8, 0.8, 0, 0
    assert row["nearest_l1"] == pytest.approx(4.4 / 5)
    assert row["one_hot_l1"] == pytest.approx(1.6 / 5)


def test_the_check_reads_gt_columns_in_the_streams_joint_order(tmp_path, capsys):
    """A bar stored leaf first: the stream reorders joints root first, and the GT skin columns must
    follow, else nearest bone (the bar's own GT rule) would miss."""
    bar = bar_asset("reversed_0", "articulated")
    reverse = [2, 1, 0]  # stored joint i is the bar's joint reverse[i]
    rig = Rig(BAR_JOINTS[reverse], np.array([1, 2, -1]), weights=bar.rig.weights[:, reverse])
    with DatasetWriter(tmp_path / "set", shard_size=8) as writer:
        writer.write(bar_asset("bar_0", "humanoid"), split="test")
        writer.write(Asset(bar.key, bar.vertices, bar.faces, rig, category="articulated"), split="test")
    check.main(["--data", str(tmp_path / "set" / "*.tar")])
    lines = {line.split()[0]: line.split()[1:] for line in capsys.readouterr().out.splitlines()}
    header = lines.pop("category")
    for category in ("articulated", "humanoid", "all"):
        row = dict(zip(header, map(float, lines[category])))
        assert row["argmax_agree"] == 1.0 and row["nearest_l1"] == 0.0 and row["one_hot_l1"] == 0.0
    assert dict(zip(header, map(float, lines["all"])))["shapes"] == 2
