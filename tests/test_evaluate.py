"""`rig-lightning evaluate`: its averages equal the functional metrics computed shape by shape."""

from __future__ import annotations

import json
import tarfile

import numpy as np
import pytest
import torch

from rig_lightning.__main__ import main
from rig_lightning.data import ExampleConfig, collate
from rig_lightning.data.examples import key_generator, make_example
from rig_lightning.inference import vertex_normals
from rig_lightning.io.shards import decode_sample
from rig_lightning.metrics import functional as F
from rig_lightning.model import Skeleton
from rig_lightning.model_files import load_model

MAX_JOINTS = 8  # generated joints: keeps the untrained tiny model quick


pytestmark = pytest.mark.usefixtures("single_thread")


def read_tar(path):
    """The samples of one shard, read with the standard library: {key: {field: bytes}} in order."""
    samples: dict[str, dict] = {}
    with tarfile.open(path) as tar:
        for member in tar.getmembers():
            key, field = member.name.split(".", 1)
            samples.setdefault(key, {"__key__": key})[field] = tar.extractfile(member).read()
    return list(samples.values())


def expected_metrics(model, shard, seed):
    """Every metric of every shape of `shard`, computed here with the functional API, averaged."""
    assets = [decode_sample(sample) for sample in read_tar(shard)]
    config = ExampleConfig(model.config.num_points, model.config.max_joints)
    examples = [make_example(asset, config, key_generator(seed, asset.key)) for asset in assets]
    batch = collate(examples, model.config.max_joints)
    points, normals = batch["points"], batch["normals"]
    with torch.inference_mode():
        predicted = model.generate(
            points, normals, max_joints=MAX_JOINTS, generator=torch.Generator().manual_seed(seed)
        )
        gt = [(torch.from_numpy(e.joints), torch.from_numpy(e.parents)) for e in examples]
        parents = model.predict_parents(points, normals, [j for j, _ in gt])
        rows = []
        for i, (asset, example) in enumerate(zip(assets, examples)):
            vertices = asset.vertices  # shards are in the metric frame
            (weights,) = model.skin_weights(
                points[i : i + 1],
                normals[i : i + 1],
                [Skeleton(*gt[i])],
                query=[torch.from_numpy(vertices)],
                query_normals=[torch.from_numpy(vertex_normals(vertices, asset.faces))],
            )
            gj, gp = example.joints, example.parents
            row = F.skeleton_scores(predicted[i].joints, predicted[i].parents, gj, gp, example.feature_size)
            row["predicted_joints"] = len(predicted[i].joints)
            row["joint_count_error"] = abs(len(predicted[i].joints) - len(gj))
            row["connectivity_accuracy"] = F.connectivity_accuracy(parents[i], gp)
            row["connectivity_cd_b2b"] = F.cd_b2b(gj, parents[i], gj, gp)
            row["connectivity_edit_distance"] = F.tree_edit_distance(parents[i], gp)
            skin = F.skinning_scores(weights, asset.rig.weights[:, example.order], rel_threshold=0.5)
            row |= {f"skin_{k}": v for k, v in skin.items()}
            rows.append(row)
    return {key: np.mean([row[key] for row in rows]) for key in rows[0]}, len(rows)


def test_evaluate_equals_the_functional_metrics(tiny_model_dir, synthetic_shards, tmp_path, capsys):
    out = tmp_path / "eval"
    code = main(
        [
            "evaluate",
            "--model",
            str(tiny_model_dir),
            "--data",
            str(synthetic_shards),
            "--out",
            str(out),
            "--max_joints",
            str(MAX_JOINTS),
            "--batch_size",
            "16",
            "--seed",
            "3",
            "--gallery",
            "2",
        ]
    )
    assert code == 0
    assert "3/3 [" in capsys.readouterr().err  # the progress bar's total: the 3 test shapes of index.json
    report = json.loads((out / "metrics.json").read_text())
    want, count = expected_metrics(load_model(tiny_model_dir), synthetic_shards / "test-000000.tar", seed=3)
    assert report["num_shapes"] == count == 3 and report["num_invalid"] == 0
    for key, value in want.items():
        assert report[key] == pytest.approx(value, rel=1e-4, abs=1e-6), key
    for key in (
        "iou",
        "precision",
        "recall",
        "cd_j2j",
        "cd_j2b",
        "cd_b2b",
        "connectivity_accuracy",
        "edit_distance",
        "skin_precision",
        "skin_recall",
        "skin_avg_l1",
    ):  # the keys docs/downstream.md lists for metrics.json
        assert key in report
    assert report["settings"]["split"] == "test" and report["skipped"] == {}
    assert report["settings"]["sampling_steps"] == 5  # the tiny model of conftest.py
    table = (out / "metrics.md").read_text()
    assert f"| `cd_j2j` | {report['cd_j2j']:.4f} |" in table
    assert (out / "gallery.png").read_bytes()[:4] == b"\x89PNG"


def test_missing_data_is_one_clear_line(tiny_model_dir, tmp_path, capsys):
    code = main(
        [
            "evaluate",
            "--model",
            str(tiny_model_dir),
            "--data",
            str(tmp_path / "nothing"),
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 2
    assert capsys.readouterr().err.strip() == (
        f"rig-lightning evaluate: shard '{tmp_path / 'nothing'}' does not exist"
    )
