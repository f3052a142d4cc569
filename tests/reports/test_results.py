"""reports/results.py: the report by category, end to end on a few hand-made shapes with a tiny
model, and the numbers it writes traced back to their inputs."""

from __future__ import annotations

import json

import pytest

from tests.reports.report_data import write_bars
from tests.scripts import script_module

results_markdown = script_module("reports", "results_markdown")
results = script_module("reports", "results")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """evaluate + report on 2 synthetic categories (3 and 1 bars, limit 2) and 1 real one (2 bars),
    with a tiny network of random weights that stops by 8 joints (5 sampling steps)."""
    import torch

    from rig_lightning.model import RigAnything
    from rig_lightning.model_files import save_model

    folder = tmp_path_factory.mktemp("report")
    torch.manual_seed(0)
    tiny_model_dir = folder / "model"
    save_model(RigAnything.from_preset("tiny", max_joints=8, sampling_steps=5), tiny_model_dir)
    synthetic = write_bars(folder / "synthetic", {"humanoid": 3, "serpent": 1}, split="train")
    real = write_bars(folder / "real", {"articulated": 2}, package="somepackage")
    options = [
        "--synthetic",
        str(synthetic),
        "--real",
        str(real),
        "--scores",
        str(folder / "scores.json"),
        "--doc",
        str(folder / "RESULTS.md"),
        "--gallery",
        str(folder / "gallery.png"),
        "--model",
        str(tiny_model_dir),
        "--limit",
        "2",
    ]
    results.main(["evaluate", *options])
    results.main(["report", *options])
    return folder


def test_every_category_is_scored_on_its_own_shapes_and_pooled(report):
    scores = json.loads((report / "scores.json").read_text())
    synthetic, real = scores["sets"]["synthetic"], scores["sets"]["real"]
    assert {k: v["shapes"] for k, v in synthetic["categories"].items()} == {"humanoid": 2, "serpent": 1}
    assert synthetic["all"]["shapes"] == 3 and real["all"]["shapes"] == 2
    assert real["categories"]["articulated"]["packages"] == {"somepackage": 2}
    for data in (synthetic, real):
        for entry in (*data["categories"].values(), data["all"]):
            methods = entry["methods"]
            assert methods["model"]["num_shapes"] == entry["shapes"]
            # the bars' GT weights are one-hot by nearest bone: that baseline is exact
            assert methods["nearest_bone"]["skin_avg_l1"] == 0.0
            assert 0 <= methods["random"]["iou"] <= 1 and methods["random"]["cd_j2j"] > 0
            assert methods["spanning_tree"]["connectivity_accuracy"] == 1.0  # a bar's MST is the bar
    assert scores["provenance"]["limit"] == 2
    assert scores["provenance"]["model"]["sha256"] and scores["provenance"]["date"]


def test_the_report_prints_the_numbers_of_the_scores_file(report):
    scores = json.loads((report / "scores.json").read_text())
    doc = (report / "RESULTS.md").read_text()
    assert "A quick check, not the report" in doc and "first 2 shapes of each category" in doc
    model = scores["sets"]["synthetic"]["categories"]["humanoid"]["methods"]["model"]
    row = next(line for line in doc.splitlines() if line.startswith("| humanoid | 2 | **model** |"))
    assert row.split(" | ")[3] == f"{model['iou']:.3f}"
    assert "| **all** | 3 | **model** |" in doc
    assert scores["provenance"]["commit"].split()[0] in doc
    assert (
        report / "gallery.png"
    ).stat().st_size > 0 and "![real meshes rigged by the model](gallery.png)" in doc


def test_missed_targets_say_by_how_much_and_the_curves_rate_per_hour():
    # IoU 0.4, 0.5, 0.6, 0.7 at 0, 60, 120, 180 minutes: the last 2 hours' 3 rows lie on a line of 0.1 per hour
    curve = [
        {"minutes": 60.0 * i, "step": 1000.0 * i, "lr": 1e-4, "val/iou": 0.4 + 0.1 * i, "val/cd_j2j": 0.05}
        for i in range(4)
    ]
    assert results_markdown.curve_trend(curve, "val/iou") == pytest.approx((0.5, 0.7, 0.1, 3))
    noisy = [dict(row, **{"val/iou": iou}) for row, iou in zip(curve, (0.5, 0.7, 0.5, 0.7))]
    assert results_markdown.curve_trend(noisy, "val/iou")[2] == pytest.approx(0.0)  # up, down, up: flat
    assert results_markdown.curve_trend(curve[:2], "val/iou") is None
    sets = {"synthetic": {"all": {"methods": {"model": {"iou": 0.70, "cd_j2j": 0.030}}}}}
    text = "\n".join(results_markdown.missed_section(sets, curve))
    assert "- joint IoU, synthetic: 0.700 against 0.75 (short by 0.050)" in text
    assert "CD-J2J, synthetic" not in text  # 0.030 meets its target of 0.035
    assert (
        "its 3 rows of the last 2 training hours goes IoU 0.500 -> 0.700 (+0.100 per training hour)" in text
    )
    assert "would need about 0.5 more training hours" in text  # (0.75 - 0.7) / 0.1
    slow = [
        dict(row, **{"val/iou": 0.6 + 0.01 * i}) for i, row in enumerate(curve)
    ]  # 12 hours to go, 3 trained
    assert "more hours of this recipe will not close it" in "\n".join(
        results_markdown.missed_section(sets, slow)
    )
    assert (
        results_markdown.missed_section({"synthetic": {"all": {"methods": {"model": {"iou": 0.8}}}}}, curve)
        == []
    )
