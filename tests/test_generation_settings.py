"""A model's generation settings (generation.json) reach the sampler of `rig`, `evaluate` and
`rig_mesh`; explicit arguments win; a folder without them samples as before (1.0, 4 or 1)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import torch
import trimesh

import rig_lightning
from rig_lightning.__main__ import main
from rig_lightning.model import RigAnything
from rig_lightning.model_files import GENERATION_FILE, GenerationSettings, ModelError, load_model, save_model

pytestmark = pytest.mark.usefixtures("single_thread")

SETTINGS = GenerationSettings(temperature=0.2, pointer_temperature=0.6, num_samples=3)


@pytest.fixture(scope="module")
def model_dirs(tmp_path_factory):
    """(folder with SETTINGS in generation.json, folder without generation.json) of one tiny network."""
    torch.manual_seed(0)
    network = RigAnything.from_preset("tiny", sampling_steps=2)
    with_settings, without = tmp_path_factory.mktemp("with"), tmp_path_factory.mktemp("without")
    save_model(network, with_settings, generation=SETTINGS)
    save_model(network, without)
    return with_settings, without


@pytest.fixture
def sampler_calls(monkeypatch):
    """The (temperature, pointer_temperature, num_samples) of every `RigAnything.generate` call."""
    calls = []
    generate = RigAnything.generate

    def recording(self, *args, **kwargs):
        calls.append((kwargs["temperature"], kwargs.get("pointer_temperature"), kwargs["num_samples"]))
        return generate(self, *args, **kwargs)

    monkeypatch.setattr(RigAnything, "generate", recording)
    return calls


def mesh_file(tmp_path):
    path = tmp_path / "capsule.obj"
    trimesh.creation.capsule(height=1.0, radius=0.2, count=[6, 6]).export(path)
    return path


def test_a_folder_and_a_checkpoint_carry_their_settings(model_dirs, tmp_path):
    with_settings, without = model_dirs
    assert json.loads((with_settings / GENERATION_FILE).read_text()) == {
        "temperature": 0.2,
        "pointer_temperature": 0.6,
        "num_samples": 3,
    }
    assert load_model(with_settings).generation == SETTINGS
    assert load_model(without).generation == GenerationSettings(1.0, None, None)
    network = load_model(with_settings)
    checkpoint = tmp_path / "run.ckpt"
    torch.save(
        {
            "state_dict": {f"network.{k}": v for k, v in network.state_dict().items()},
            "hyper_parameters": {"network": network.config, "temperature": 0.3, "num_samples": 2},
        },
        checkpoint,
    )
    assert load_model(checkpoint).generation == GenerationSettings(0.3, None, 2)


@pytest.mark.parametrize(
    ("args", "want"),
    [
        ([], (0.2, 0.6, 3)),  # the model's
        (["--temperature", "0.5", "--samples", "2"], (0.5, 0.6, 2)),  # each argument given wins
        (["--pointer_temperature", "0"], (0.2, 0.0, 3)),
    ],
)
def test_rig_samples_with_the_model_settings_unless_told(model_dirs, tmp_path, sampler_calls, args, want):
    command = [
        "rig",
        str(mesh_file(tmp_path)),
        "--out",
        str(tmp_path / "out"),
        "--model",
        str(model_dirs[0]),
        "--max_joints",
        "2",
        *args,
    ]
    assert main(command) == 0
    assert sampler_calls == [want]
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())["settings"]
    assert (summary["temperature"], summary["pointer_temperature"], summary["samples"]) == want


def test_a_model_without_settings_rigs_as_before(model_dirs, tmp_path, sampler_calls):
    command = [
        "rig",
        str(mesh_file(tmp_path)),
        "--out",
        str(tmp_path / "out"),
        "--model",
        str(model_dirs[1]),
        "--max_joints",
        "2",
    ]
    assert main(command) == 0
    assert sampler_calls == [(1.0, None, 4)]


def test_evaluate_samples_with_the_model_settings(model_dirs, synthetic_shards, tmp_path, sampler_calls):
    for folder, want in zip(model_dirs, [(0.2, 0.6, 3), (1.0, None, 1)]):
        sampler_calls.clear()
        command = [
            "evaluate",
            "--model",
            str(folder),
            "--data",
            str(synthetic_shards),
            "--out",
            str(tmp_path / folder.name),
            "--max_joints",
            "2",
            "--batch_size",
            "16",
            "--gallery",
            "0",
        ]
        assert main(command) == 0
        assert set(sampler_calls) == {want}
        settings = json.loads((tmp_path / folder.name / "metrics.json").read_text())["settings"]
        assert (settings["temperature"], settings["pointer_temperature"], settings["samples"]) == want


def test_rig_mesh_uses_the_settings_of_a_path_or_a_loaded_model(model_dirs, sampler_calls):
    mesh = trimesh.creation.capsule(height=1.0, radius=0.2, count=[6, 6])
    by_path = rig_lightning.rig_mesh(mesh.vertices, mesh.faces, model=str(model_dirs[0]), max_joints=2)
    by_object = rig_lightning.rig_mesh(
        mesh.vertices, mesh.faces, model=rig_lightning.load_model(str(model_dirs[0])), max_joints=2
    )
    rig_lightning.rig_mesh(mesh.vertices, mesh.faces, model=str(model_dirs[0]), max_joints=2, temperature=0.0)
    assert sampler_calls == [(0.2, 0.6, 3), (0.2, 0.6, 3), (0.0, 0.6, 3)]
    np.testing.assert_array_equal(by_path.joints, by_object.joints)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('{"temperature": 0.2, "top_k": 5}', "unknown generation settings ['top_k']"),
        ('{"num_samples": 0}', "generation settings need temperatures >= 0 and num_samples >= 1"),
        ("[0.2]", "expected a JSON object"),
    ],
)
def test_a_broken_generation_file_names_itself(model_dirs, tmp_path, text, message):
    save_model(load_model(model_dirs[1]), tmp_path)
    (tmp_path / GENERATION_FILE).write_text(text)
    with pytest.raises(ModelError, match=re.escape(message)) as error:
        load_model(tmp_path)
    assert str(tmp_path / GENERATION_FILE) in str(error.value)
