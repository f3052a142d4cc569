"""The model shipped in the package: `rig` uses it by default and rigs a creature it never saw."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import trimesh

from data_tools.synth.generate import generate_asset
from rig_lightning.__main__ import main
from rig_lightning.io.gltf import read_gltf
from rig_lightning.io.rignet import read_rignet
from rig_lightning.model import PRESETS
from rig_lightning.model_files import load_model, shipped_model_dir
from rig_lightning.rig import check_tree

SHIPPED_LIMIT_BYTES = 25 * 2**20  # at most 25 MB in the package, so that the wheel stays quick to install

pytestmark = pytest.mark.usefixtures("single_thread")


def test_the_shipped_model_is_the_small_preset_within_the_size_limit():
    folder = shipped_model_dir()
    assert folder is not None, "rig_lightning/assets/model is missing: rig has no default model"
    assert sum(path.stat().st_size for path in folder.iterdir()) <= SHIPPED_LIMIT_BYTES
    model = load_model(folder)
    # the campaign's network (configs/campaign.yaml), exported to sample with 10 diffusion steps
    assert model.config == replace(PRESETS["small"], sampling_steps=10)
    card = (folder / "README.md").read_text()
    assert "## Validation metrics" in card and "## Training campaign" in card  # how it was trained, on what


def test_the_shipped_model_rigs_an_unseen_creature_into_a_valid_tree(tmp_path):
    asset = generate_asset(seed=99, index=1)  # a quadruped of the report's test seed
    vertices = asset.vertices * 50.0 + np.array([10.0, 200.0, -30.0])  # in its own units and placement
    mesh_path = tmp_path / "creature.obj"
    trimesh.Trimesh(vertices, asset.faces, process=False).export(mesh_path)

    assert main(["rig", str(mesh_path), "--out", str(tmp_path / "out")]) == 0  # no --model: the shipped one

    (entry,) = json.loads((tmp_path / "out" / "summary.json").read_text())["inputs"]
    assert "error" not in entry  # its speed is benchmarks/rig_speed.py's to measure, not a test's
    rigged = read_rignet(mesh_path, tmp_path / "out" / "creature_rig.txt")
    rig = rigged.rig
    assert rig.num_joints == entry["joints"] >= 2
    check_tree(rig.parents)  # one root, no cycle
    assert rig.weights.shape == (len(vertices), rig.num_joints)
    np.testing.assert_allclose(rig.weights.sum(1), 1, atol=1e-3)
    # the joints were moved back to the creature's placement: near its bounding box, far from the origin
    low, high = vertices.min(0), vertices.max(0)
    margin = 0.25 * (high - low).max()
    assert ((rig.joints > low - margin) & (rig.joints < high + margin)).all()
    glb = read_gltf(tmp_path / "out" / "creature.glb")  # the reader prunes bones with no weight below them
    np.testing.assert_allclose(glb.vertices, vertices, rtol=1e-6)
    assert 2 <= glb.rig.num_joints <= rig.num_joints
    np.testing.assert_allclose(glb.rig.weights.sum(1), 1, atol=1e-3)
