"""Add how a campaign model was trained to its model card: its data with their licences, its
stretches (steps, training hours, how much of the machine it had) and its last validation.

    python reports/model_card.py rig_lightning/assets/model --curve results/campaign/small.csv \
        --data data/synthetic data/synthetic_v2 data/real --machine "2-core AMD EPYC, 24 GB, no GPU"

`rig-lightning export` writes a card from the checkpoint alone (network, settings, the last
validation); a campaign's checkpoint does not know its stretches nor the licences of its data.
This writes them, from the campaign's CSV log (`benchmarks/learning_curve.py`) and each dataset's
index.json (and, for real data, the manifest.json of `rig-data packages`), as a
"## Training campaign" section that replaces any earlier one.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
from pathlib import Path

SECTION = "## Training campaign"
SYNTHETIC_LICENCE = "procedural (`rig-data synth`), made by this project: Apache-2.0"
SHOWN_METRICS = {  # CSV column -> what the card calls it
    "val/cd_j2j": "CD-J2J",
    "val/cd_b2b": "CD-B2B",
    "val/iou": "joint IoU",
    "val/precision": "joint precision",
    "val/recall": "joint recall",
    "val/connectivity_accuracy": "connectivity (GT joints)",
    "val/skin_points_avg_l1": "skin avg L1 (GT skeleton, sampled points)",
}


def dataset_rows(folder: Path) -> list[str]:
    """Table rows for one dataset: its training assets and licences (per package for real data)."""
    index = json.loads((folder / "index.json").read_text())
    train = index["splits"]["train"]["num_samples"]
    manifest = folder / "manifest.json"
    if not manifest.exists():
        return [f"| `{folder.name}` | {train:,} | {SYNTHETIC_LICENCE} |"]
    packages = json.loads(manifest.read_text())["packages"]
    rows = []
    for package in sorted(packages, key=lambda p: (p["split"], p["package"])):
        if package["split"] == "train":
            rows.append(
                f"| `{folder.name}`: {package['package']} | {package['kept']} | {package['licence']} |"
            )
        else:  # a test package: never trained on
            rows.append(f"| `{folder.name}`: {package['package']} | 0 (test split) | {package['licence']} |")
    return rows


def stretch_rows(rows: list[dict]) -> list[str]:
    """One table row per stretch of the curve: steps, training minutes, the machine's share."""
    out, start = [], {"step": 0.0, "minutes": 0.0}
    for stretch in sorted({int(float(r["stretch"])) for r in rows}):
        part = [r for r in rows if int(float(r["stretch"])) == stretch]
        cpu = statistics.median(float(r["cpu_per_second"]) for r in part)
        load = statistics.median(float(r["load"]) for r in part)
        end = part[-1]
        out.append(
            f"| {stretch} | {float(start['step']):,.0f} - {float(end['step']):,.0f} | "
            f"{float(start['minutes']):.1f} - {float(end['minutes']):.1f} | {cpu:.2f} | {load:.1f} |"
        )
        start = end
    return out


def campaign_section(curve: Path, datasets: list[Path], machine: str) -> str:
    """The card's "## Training campaign" section."""
    with curve.open(newline="") as file:
        rows = list(csv.DictReader(file))
    last = rows[-1]
    hours = float(last["minutes"]) / 60
    lines = [
        SECTION,
        "",
        f"{float(last['step']):,.0f} optimizer steps, {float(last['samples']):,.0f} samples, {hours:.2f} hours "
        f"of training on {machine} (validation time left out), in {len({r['stretch'] for r in rows})} "
        f"stretches that each resumed the last one's checkpoint; the log is `{curve.as_posix()}` and "
        "which stretch read which data is in its folder's README.md.",
        "",
        "| stretch | steps | training minutes | CPU cores it had (median) | load (median) |",
        "|---|---|---|---|---|",
        *stretch_rows(rows),
        "",
        "Training data (the test splits and the evaluation seeds were never trained on):",
        "",
        "| dataset | training assets | licence |",
        "|---|---|---|",
        *(row for folder in datasets for row in dataset_rows(folder)),
        "",
        "Weights trained on share-alike assets (CC-BY-SA) may carry that licence's terms; check them "
        "before redistributing the model.",
        "",
        f"Last validation (step {float(last['step']):,.0f}; the validation shapes of `{datasets[0].name}`, best of "
        "the generation settings' skeletons):",
        "",
        "| metric | value |",
        "|---|---|",
        *(f"| {name} | {float(last[key]):.4f} |" for key, name in SHOWN_METRICS.items() if last.get(key)),
        "",
    ]
    return "\n".join(lines)


def write_card(model: Path, section: str) -> None:
    """Put `section` at the end of the model's README.md, in place of an earlier one."""
    card = model / "README.md"
    text = card.read_text()
    if SECTION in text:
        text = text[: text.index(SECTION)]
    card.write_text(text.rstrip() + "\n\n" + section)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", type=Path, help="an exported model folder (rig-lightning export)")
    parser.add_argument("--curve", type=Path, required=True, help="the campaign's CSV log")
    parser.add_argument("--data", type=Path, nargs="+", required=True, help="the training datasets")
    parser.add_argument("--machine", required=True, help="what the campaign trained on, in words")
    args = parser.parse_args(argv)
    write_card(args.model, campaign_section(args.curve, args.data, args.machine))


if __name__ == "__main__":
    main()
