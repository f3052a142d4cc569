"""`rig-lightning export` and `load_model`: checkpoint -> plain model folder -> the same network."""

from __future__ import annotations

import json
from dataclasses import asdict

import lightning as L
import pytest
import torch
from lightning.pytorch.callbacks import EMAWeightAveraging, ModelCheckpoint
from safetensors.torch import load_file

from rig_lightning.__main__ import main
from rig_lightning.data import RigDataModule
from rig_lightning.model import RigAnything, RigAnythingConfig
from rig_lightning.model_files import (
    CONFIG_FILE,
    GENERATION_FILE,
    WEIGHTS_FILE,
    GenerationSettings,
    ModelError,
    load_model,
    read_checkpoint,
    save_model,
)
from rig_lightning.training import RigLightningModule

pytestmark = pytest.mark.usefixtures("single_thread")


@pytest.fixture(scope="module")
def ema_checkpoint(synthetic_shards, tmp_path_factory):
    """A checkpoint saved during (not after: the callback then copies the average into the live
    weights) a 3-step fit of the tiny network with EMA weight averaging."""
    torch.manual_seed(0)
    network = RigAnythingConfig.from_preset("tiny", sampling_steps=5)
    module = RigLightningModule(
        network=network, warmup_steps=1, lr=1e-2, temperature=0.2, pointer_temperature=0.6, num_samples=3
    )
    data = RigDataModule(
        train=str(synthetic_shards),
        num_points=64,
        batch_size=2,
        num_workers=0,
        batches_per_epoch=3,
        pose_probability=0.0,
    )
    folder = tmp_path_factory.mktemp("fit")
    saver = ModelCheckpoint(dirpath=folder, filename="step3", every_n_train_steps=3)
    trainer = L.Trainer(
        max_steps=3,
        accelerator="cpu",
        logger=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        limit_val_batches=0,
        callbacks=[EMAWeightAveraging(decay=0.5), saver],
    )
    trainer.fit(module, datamodule=data)
    return folder / "step3.ckpt"


def test_export_load_generate_equals_the_checkpoint_network(ema_checkpoint, tmp_path, capsys):
    out = tmp_path / "model"
    assert main(["export", "--ckpt", str(ema_checkpoint), "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["README.md", CONFIG_FILE, GENERATION_FILE, WEIGHTS_FILE]

    exported = load_model(out)
    reference = RigLightningModule.load_from_checkpoint(
        ema_checkpoint, map_location="cpu", weights_only=False
    ).network.eval()
    points = torch.rand(2, 64, 3) - 0.5
    normals = torch.nn.functional.normalize(torch.randn(2, 64, 3), dim=-1)
    got, want = (
        net.generate(points, normals, max_joints=6, num_samples=2, generator=torch.Generator().manual_seed(3))
        for net in (exported, reference)
    )
    for a, b in zip(got, want):
        torch.testing.assert_close(a.joints, b.joints, rtol=0, atol=0)
        assert a.parents.tolist() == b.parents.tolist()
    assert json.loads((out / CONFIG_FILE).read_text()) == asdict(
        RigAnythingConfig.from_preset("tiny", sampling_steps=5)
    )


def test_sampling_steps_set_at_export_change_only_the_schedule(ema_checkpoint, tmp_path, capsys):
    run_steps, fewer = tmp_path / "run_steps", tmp_path / "fewer"
    main(["export", "--ckpt", str(ema_checkpoint), "--out", str(run_steps)])
    assert main(["export", "--ckpt", str(ema_checkpoint), "--out", str(fewer), "--sampling_steps=2"]) == 0
    config = json.loads((fewer / CONFIG_FILE).read_text())
    assert config == json.loads((run_steps / CONFIG_FILE).read_text()) | {"sampling_steps": 2}  # run's: 5
    weights = [load_file(folder / WEIGHTS_FILE) for folder in (fewer, run_steps)]
    assert weights[0].keys() == weights[1].keys()
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])
    assert len(load_model(fewer).joint_head.schedule.steps) == 2
    card = "the run sampled, and so validated, with 5"
    assert card in (fewer / "README.md").read_text() and card not in (run_steps / "README.md").read_text()
    assert (
        main(["export", "--ckpt", str(ema_checkpoint), "--out", str(tmp_path / "x"), "--sampling_steps=0"])
        == 2
    )
    assert (
        "--sampling_steps 0: need 1 <= sampling_steps <= diffusion_steps (this run's diffusion_steps: 1000)"
        in capsys.readouterr().err
    )


def test_the_export_carries_the_generation_settings_of_validation(ema_checkpoint, tmp_path):
    main(["export", "--ckpt", str(ema_checkpoint), "--out", str(tmp_path)])
    assert json.loads((tmp_path / GENERATION_FILE).read_text()) == {
        "temperature": 0.2,
        "pointer_temperature": 0.6,
        "num_samples": 3,
    }
    assert (
        load_model(tmp_path).generation
        == load_model(ema_checkpoint).generation
        == GenerationSettings(0.2, 0.6, 3)
    )
    card = (tmp_path / "README.md").read_text()
    assert "## Generation (generation.json)" in card
    assert "| `temperature` | 0.2 |" in card and "| `num_samples` | 3 |" in card


def test_the_exported_weights_are_the_ema_weights(ema_checkpoint, tmp_path):
    checkpoint = read_checkpoint(ema_checkpoint)
    assert "current_model_state" in checkpoint  # EMAWeightAveraging moved the live weights there
    main(["export", "--ckpt", str(ema_checkpoint), "--out", str(tmp_path)])
    state = load_model(tmp_path).state_dict()
    ema = {k[len("network.") :]: v for k, v in checkpoint["state_dict"].items() if k.startswith("network.")}
    live = {
        k[len("network.") :]: v
        for k, v in checkpoint["current_model_state"].items()
        if k.startswith("network.")
    }
    assert state.keys() == ema.keys()
    for key in state:
        torch.testing.assert_close(state[key], ema[key], rtol=0, atol=0)
    assert any(not torch.equal(ema[k], live[k]) for k in ema)  # so the test can tell them apart
    card = (tmp_path / "README.md").read_text()
    assert "EMA (EMAWeightAveraging)" in card and "3 optimizer steps" in card
    assert f"`train` | {checkpoint['datamodule_hyper_parameters']['train']}" in card


def test_a_checkpoint_loads_directly_like_its_export(ema_checkpoint, tmp_path):
    main(["export", "--ckpt", str(ema_checkpoint), "--out", str(tmp_path)])
    direct, exported = load_model(ema_checkpoint).state_dict(), load_model(tmp_path).state_dict()
    assert all(torch.equal(direct[k], exported[k]) for k in direct)


def test_float16_export_loads_as_float32_within_half_rounding(tmp_path):
    torch.manual_seed(0)
    model = RigAnything.from_preset("tiny")
    save_model(model, tmp_path, dtype="float16")
    loaded = load_model(tmp_path)
    for (key, want), got in zip(model.state_dict().items(), loaded.state_dict().values()):
        assert got.dtype == torch.float32, key
        torch.testing.assert_close(got, want, rtol=1e-3, atol=1e-4)
    assert (tmp_path / WEIGHTS_FILE).stat().st_size < 0.6 * 4 * sum(p.numel() for p in model.parameters())


def test_refuses_a_non_empty_folder_unless_overwrite(ema_checkpoint, tmp_path, capsys):
    (tmp_path / "notes.txt").write_text("keep me")
    assert main(["export", "--ckpt", str(ema_checkpoint), "--out", str(tmp_path)]) == 2
    assert capsys.readouterr().err.strip() == (
        f"rig-lightning export: {tmp_path}: the folder is not empty; pass --overwrite to replace its model files"
    )
    assert not (tmp_path / WEIGHTS_FILE).exists()
    assert main(["export", "--ckpt", str(ema_checkpoint), "--out", str(tmp_path), "--overwrite"]) == 0
    assert (tmp_path / WEIGHTS_FILE).is_file() and (tmp_path / "notes.txt").read_text() == "keep me"


def test_a_missing_or_foreign_checkpoint_is_one_clear_line(tmp_path, capsys):
    assert main(["export", "--ckpt", str(tmp_path / "nope.ckpt"), "--out", str(tmp_path / "m")]) == 2
    assert (
        capsys.readouterr().err.strip()
        == f"rig-lightning export: {tmp_path / 'nope.ckpt'}: no such checkpoint file"
    )
    foreign = tmp_path / "other.ckpt"
    torch.save({"state_dict": {"encoder.weight": torch.zeros(2)}, "hyper_parameters": {}}, foreign)
    assert main(["export", "--ckpt", str(foreign), "--out", str(tmp_path / "m")]) == 2
    assert "has no hyper_parameters['network']" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("files", "message"),
    [
        ({}, "not an exported model folder (no config.json)"),
        ({CONFIG_FILE: "{not json"}, "config.json: not readable JSON"),
        ({CONFIG_FILE: '{"width": 64, "colour": 1}'}, "unknown network config fields ['colour']"),
        (
            {CONFIG_FILE: '{"width": 65, "heads": 2}'},
            "invalid network config (width 65 is not divisible by heads 2)",
        ),
    ],
)
def test_broken_model_folders_name_the_problem(tmp_path, files, message):
    save_model(RigAnything.from_preset("tiny"), tmp_path)
    (tmp_path / CONFIG_FILE).unlink()
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    with pytest.raises(ModelError) as error:
        load_model(tmp_path)
    assert message in str(error.value) and str(tmp_path) in str(error.value)


def test_weights_that_do_not_fit_the_config(tmp_path):
    save_model(RigAnything.from_preset("tiny"), tmp_path)
    (tmp_path / CONFIG_FILE).write_text(json.dumps(asdict(RigAnythingConfig.from_preset("tiny", width=32))))
    with pytest.raises(ModelError, match="the weights do not fit the config"):
        load_model(tmp_path)


# the configs' layout (save_dir runs, name quickstart, default_root_dir runs/quickstart), and
# the tests' (save_dir = default_root_dir)
@pytest.mark.parametrize("log_folder", ["version_0", "quickstart/version_0"])
def test_the_model_card_lists_the_last_validation_row_of_the_run_log(ema_checkpoint, tmp_path, log_folder):
    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    (run / "checkpoints" / "last.ckpt").write_bytes(ema_checkpoint.read_bytes())
    (run / log_folder).mkdir(parents=True)
    (run / log_folder / "metrics.csv").write_text(
        "epoch,step,train/loss,val/iou,val/cd_j2j\n0,1,8.5,,\n0,2,,0.25,0.125\n0,3,8.1,,\n"
    )
    main(["export", "--ckpt", str(run / "checkpoints" / "last.ckpt"), "--out", str(tmp_path / "model")])
    card = (tmp_path / "model" / "README.md").read_text()
    assert "| `metrics.csv step` | 2 |" in card
    assert "| `val/iou` | 0.25 |" in card and "| `val/cd_j2j` | 0.125 |" in card
    assert "train/loss" not in card
