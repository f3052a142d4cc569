"""reports/model_card.py: the campaign section of a model card, traced back to its inputs."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from tests.scripts import script_module

model_card = script_module("reports", "model_card")


def write_dataset(folder: Path, train: int, packages: list[dict] | None = None) -> Path:
    folder.mkdir()
    (folder / "index.json").write_text(json.dumps({"splits": {"train": {"num_samples": train}}}))
    if packages is not None:
        (folder / "manifest.json").write_text(json.dumps({"packages": packages}))
    return folder


def test_the_card_gets_stretches_data_licences_and_the_last_validation(tmp_path):
    curve = tmp_path / "curve.csv"
    rows = [  # two stretches: steps 0-200 in 0-20 minutes, then 200-300 up to 35 minutes
        {"stretch": 0, "step": 100, "minutes": 10.0, "samples": 1600, "cpu_per_second": 1.5, "load": 4.0},
        {"stretch": 0, "step": 200, "minutes": 20.0, "samples": 3200, "cpu_per_second": 1.7, "load": 6.0},
        {"stretch": 1, "step": 300, "minutes": 35.0, "samples": 4800, "cpu_per_second": 2.0, "load": 1.0},
    ]
    for row, iou in zip(rows, (0.1, 0.2, 0.3)):
        row["val/iou"] = iou
    with curve.open("w", newline="") as file:
        writer = csv.DictWriter(file, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    synthetic = write_dataset(tmp_path / "synthetic", 90)
    real = write_dataset(
        tmp_path / "real",
        5,
        [
            {"package": "pkg-a", "split": "train", "kept": 5, "licence": "CC-BY-SA-3.0"},
            {"package": "pkg-b", "split": "test", "kept": 3, "licence": "CC0-1.0"},
        ],
    )
    model = tmp_path / "model"
    model.mkdir()
    (model / "README.md").write_text("# card\n\n## Training campaign\n\nan older section\n")

    model_card.write_card(model, model_card.campaign_section(curve, [synthetic, real], "a test machine"))

    card = (model / "README.md").read_text()
    assert card.startswith("# card\n\n## Training campaign") and "an older section" not in card  # replaced
    assert "300 optimizer steps, 4,800 samples, 0.58 hours of training on a test machine" in card
    assert "| 0 | 0 - 200 | 0.0 - 20.0 | 1.60 | 5.0 |" in card  # medians of the stretch's rows
    assert "| 1 | 200 - 300 | 20.0 - 35.0 | 2.00 | 1.0 |" in card
    assert "| `synthetic` | 90 | procedural" in card
    assert (
        "| `real`: pkg-a | 5 | CC-BY-SA-3.0 |" in card
        and "| `real`: pkg-b | 0 (test split) | CC0-1.0 |" in card
    )
    assert "| joint IoU | 0.3000 |" in card
