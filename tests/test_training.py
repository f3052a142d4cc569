"""RigLightningModule in real (tiny, seconds-long) fits: schedule, weight decay, validation
outputs, exact resumption, bf16 autocast."""

from __future__ import annotations

import csv
from dataclasses import replace

import lightning as L
import numpy as np
import pytest
import torch

from rig_lightning.cli import cli_main
from rig_lightning.model import PRESETS
from rig_lightning.training import RigLightningModule, adamw, batch_seed, network_inputs, warmup_cosine
from tests.model.model_helpers import random_batch


@pytest.fixture(scope="module")
def fitted(tmp_path_factory, tiny_fit_args):
    """(cli, run folder) of a 4-step fit: two epochs of 2 batches, a validation after each."""
    torch.set_num_threads(1)
    run = tmp_path_factory.mktemp("fit")
    return cli_main(["fit", *tiny_fit_args(run, 4), "--trainer.enable_progress_bar=true"]), run


def load(path):
    return torch.load(path, map_location="cpu", weights_only=False)


def test_warmup_cosine_by_hand():
    assert warmup_cosine(0, 4, 10, 0.1) == pytest.approx(0.25)
    assert warmup_cosine(3, 4, 10, 0.1) == pytest.approx(1.0)
    assert warmup_cosine(4, 4, 10, 0.1) == pytest.approx(1.0)  # cosine starts at its top
    assert warmup_cosine(7, 4, 10, 0.1) == pytest.approx(0.1 + 0.9 * 0.5)  # half way: cos = 0
    assert warmup_cosine(10, 4, 10, 0.1) == pytest.approx(0.1)
    assert warmup_cosine(50, 4, 10, 0.1) == pytest.approx(0.1)  # past the end it stays at the floor
    assert warmup_cosine(50, 4, float("inf"), 0.1) == 1.0  # no known length: constant after warmup


def test_weight_decay_applies_to_matrices_only(fitted):
    cli, _ = fitted
    decayed, plain = cli.trainer.optimizers[0].param_groups
    assert decayed["weight_decay"] == cli.model.hparams.weight_decay > 0 and plain["weight_decay"] == 0
    assert all(p.ndim >= 2 for p in decayed["params"]) and all(p.ndim < 2 for p in plain["params"])
    assert len(decayed["params"]) + len(plain["params"]) == len(list(cli.model.network.parameters()))


def test_fused_adamw_takes_the_steps_of_the_per_parameter_loop():
    """The same gradients (random, so no backward's rounding comes between them) move the
    weights of the fused optimizer as torch's per-parameter AdamW moves a copy."""
    torch.manual_seed(0)
    fused_net = RigLightningModule(PRESETS["tiny"]).network
    loop_net = RigLightningModule(PRESETS["tiny"]).network
    loop_net.load_state_dict(fused_net.state_dict())
    fused = adamw(fused_net, 1e-2, 0.05, (0.9, 0.95))
    assert fused.defaults["fused"]
    loop = torch.optim.AdamW(
        [
            {"params": [p for p in loop_net.parameters() if p.ndim >= 2], "weight_decay": 0.05},
            {"params": [p for p in loop_net.parameters() if p.ndim < 2], "weight_decay": 0.0},
        ],
        lr=1e-2,
        betas=(0.9, 0.95),
        foreach=False,
    )
    initial = [p.detach().clone() for p in fused_net.parameters()]
    for _ in range(3):
        for a, b in zip(fused_net.parameters(), loop_net.parameters()):
            a.grad = torch.randn_like(a)
            b.grad = a.grad.clone()
        fused.step()
        loop.step()
    for a, b, before in zip(fused_net.parameters(), loop_net.parameters(), initial):
        assert (a - before).abs().max() > 1e-3  # every tensor moved (three steps of lr 1e-2)
        torch.testing.assert_close(a, b)


def test_learning_rate_follows_warmup_then_cosine(fitted):
    cli, _ = fitted
    scheduler = cli.trainer.lr_scheduler_configs[0].scheduler
    hp = cli.model.hparams
    # after 4 steps the scheduler has stepped 4 times: the factor of step 4 of a 4-step run
    expected = hp.lr * warmup_cosine(4, hp.warmup_steps, 4, hp.min_lr_ratio)
    assert scheduler.get_last_lr()[0] == pytest.approx(expected) == pytest.approx(hp.lr * hp.min_lr_ratio)


def test_progress_bar_knows_the_epoch_length(fitted):
    cli, _ = fitted
    assert cli.trainer.num_training_batches == cli.datamodule.batches_per_epoch == 2
    assert cli.trainer.progress_bar_callback.train_progress_bar.total == 2  # "Epoch 1: 2/2"


def test_validation_logs_losses_metrics_and_a_picture_per_epoch(fitted):
    _, run = fitted
    [log_dir] = (run / "quickstart").glob("version_*")
    rows = list(csv.DictReader((log_dir / "metrics.csv").open()))
    validated = [row for row in rows if row.get("val/cd_j2j")]
    assert [int(row["step"]) for row in validated] == [1, 3]  # Lightning logs epoch ends at step - 1
    for key in (
        "val/loss",
        "val/joint",
        "val/connect",
        "val/skinning",
        "val/iou",
        "val/cd_b2b",
        "val/connectivity_accuracy",
        "val/skin_points_precision",
        "val/skin_points_recall",
        "val/skin_points_avg_l1",
        "val/skin_points_max_l1",
        "val/random_cd_j2j",
        "val/joint_count_error",
    ):
        assert all(row[key] != "" for row in validated), key
    # skinning on the sampled points is named apart from evaluate's mesh-vertex skin_* scores
    assert not [key for key in rows[0] if key.startswith("val/skin_") and "points" not in key]
    assert all(float(row["val/num_shapes"]) == 2 for row in validated)  # generation_shapes
    assert any(row.get("train/joint") for row in rows)
    pictures = sorted(p.name for p in (log_dir / "images").glob("*.png"))
    assert pictures == ["val_epoch000_step2.png", "val_epoch001_step4.png"]


def test_checkpoints_stay_in_the_run_folder_and_hold_the_ema_weights(fitted):
    _, run = fitted
    checkpoint = load(run / "checkpoints" / "last.ckpt")
    assert checkpoint["global_step"] == 4
    # EMAWeightAveraging stores the averaged weights as the state_dict and the trained ones apart
    name = "network.shape_tokenizer.mlp.0.weight"
    ema, current = checkpoint["state_dict"], checkpoint["current_model_state"]
    assert set(ema) == set(current) and not torch.equal(ema[name], current[name])
    assert int(checkpoint["averaging_state"]["n_averaged"]) == 4
    names = sorted(p.name for p in (run / "checkpoints").iterdir())
    assert len(names) == 2 and names[0].startswith("best-step=") and names[1] == "last.ckpt"


def fit_stopped_after_one_epoch(args: list[str]) -> None:
    """Like `rig-lightning fit`, but stopped at the end of the first epoch, as a preempted run."""

    class StopAfterFirstEpoch(L.Callback):
        def on_train_epoch_end(self, trainer, pl_module):
            trainer.should_stop = True

    cli = cli_main(args, run=False)
    cli.trainer.callbacks.append(StopAfterFirstEpoch())
    cli.trainer.fit(cli.model, datamodule=cli.datamodule)


def test_resume_from_last_takes_the_same_steps_as_an_uninterrupted_run(tmp_path, tiny_fit_args):
    torch.set_num_threads(1)
    cli_main(["fit", *tiny_fit_args(tmp_path / "whole", 4)])
    split = tmp_path / "split"
    fit_stopped_after_one_epoch(tiny_fit_args(split, 4))
    assert load(split / "checkpoints" / "last.ckpt")["global_step"] == 2
    resumed = cli_main(["fit", *tiny_fit_args(split, 4), "--ckpt_path", "last"])
    assert resumed.trainer.global_step == 4

    whole, split = load(tmp_path / "whole/checkpoints/last.ckpt"), load(split / "checkpoints/last.ckpt")
    assert whole["global_step"] == split["global_step"] == 4 and whole["epoch"] == split["epoch"]
    for key in ("state_dict", "current_model_state", "averaging_state", "optimizer_states", "lr_schedulers"):
        torch.testing.assert_close(split[key], whole[key], rtol=1e-5, atol=1e-6, msg=key)
    # the EMA callback's own state (the step it last averaged) came back too
    ema_key = next(k for k in whole["callbacks"] if k.startswith("EMAWeightAveraging"))
    assert split["callbacks"][ema_key] == whole["callbacks"][ema_key] == {"latest_update_step": 4}


def test_loading_weights_outside_fit_leaves_the_random_generator_alone(fitted):
    cli, run = fitted
    path = run / "checkpoints" / "last.ckpt"
    saved = load(path)["rng_states"]["torch"]
    type(cli.model).load_from_checkpoint(path)  # as `rig --model x.ckpt` does
    assert not torch.equal(torch.get_rng_state(), saved)


def test_bf16_mixed_fit_on_cpu_keeps_losses_in_float32(tmp_path, tiny_fit_args):
    torch.set_num_threads(1)
    cli = cli_main(["fit", *tiny_fit_args(tmp_path, 2), "--trainer.precision=bf16-mixed"])
    assert cli.trainer.precision == "bf16-mixed"
    batch = next(iter(cli.datamodule.train_dataloader()))
    with torch.autocast("cpu", dtype=torch.bfloat16):
        losses = cli.model.network(**network_inputs(batch))
    assert all(v.dtype == torch.float32 for v in losses.values())
    metrics = cli.trainer.callback_metrics
    assert torch.isfinite(metrics["train/loss"]) and torch.isfinite(metrics["val/cd_j2j"])


def test_predict_rigs_every_test_sample_once(fitted, tiny_fit_args, synthetic_shards, tmp_path):
    import json

    _, run = fitted
    cli = cli_main(
        [
            "predict",
            *tiny_fit_args(tmp_path, 1),
            "--ckpt_path",
            str(run / "checkpoints" / "last.ckpt"),
            "--return_predictions=true",
        ]
    )
    predictions = [item for batch in cli.trainer.predict_loop.predictions for item in batch]
    index = json.loads((synthetic_shards / "index.json").read_text())
    assert len(predictions) == index["splits"]["test"]["num_samples"]
    assert len({p["key"] for p in predictions}) == len(predictions)
    for p in predictions:
        k, weights = len(p["joints"]), np.asarray(p["weights"])
        assert p["parents"][0] == -1 and (np.asarray(p["parents"])[1:] < np.arange(1, k)).all()
        assert weights.shape == (len(p["vertices"]), k)  # every mesh vertex
        np.testing.assert_allclose(weights.sum(-1), 1.0, atol=1e-5)


def test_loss_weights_scale_their_terms_and_reject_unknown_names():
    network = replace(PRESETS["tiny"], joint_pointer=True)  # all four terms
    module = RigLightningModule(network, loss_weights={"skinning": 0.0, "connect": 2.0})
    batch = random_batch(network.num_points, network.max_joints, [3, 5])
    batch["skin"] = batch.pop("skin_targets")  # the data pipeline's key
    torch.manual_seed(0)  # the same diffusion noise for both evaluations
    terms = module.network(**network_inputs(batch))
    torch.manual_seed(0)
    weighted = module._losses(batch)
    plain_sum = terms["joint"] + terms["pointer"] + terms["connect"] + terms["skinning"]
    torch.testing.assert_close(terms["loss"], plain_sum)
    torch.testing.assert_close(weighted["loss"], terms["joint"] + terms["pointer"] + 2 * terms["connect"])
    with pytest.raises(ValueError, match=r"unknown loss terms \['skin'\]"):
        RigLightningModule(network, loss_weights={"skin": 0.5})


def test_predict_samples_with_the_module_temperatures():
    """predict_step (like validation, through _generation_settings) hands both temperatures
    to generate: a greedy pointer under a warm diffusion noise gives the network's own
    generate at those settings, not the one where the pointer follows `temperature`."""
    network = replace(PRESETS["tiny"], joint_pointer=True)
    module = RigLightningModule(network, temperature=1.0, pointer_temperature=0.0).eval()
    batch = random_batch(network.num_points, network.max_joints, [3, 5])
    batch["__key__"] = ["a", "b"]
    batch["mesh_vertices"] = [torch.eye(3).double(), torch.eye(3).double()]  # one triangle per shape
    batch["mesh_faces"] = [torch.tensor([[0, 1, 2]]), torch.tensor([[0, 1, 2]])]

    def generated(pointer_temperature):
        generator = torch.Generator().manual_seed(batch_seed(batch["__key__"]))  # as predict seeds it
        skeletons = module.network.generate(
            batch["points"],
            batch["normals"],
            max_joints=network.max_joints,
            temperature=1.0,
            pointer_temperature=pointer_temperature,
            generator=generator,
        )
        return [s.joints for s in skeletons]

    with torch.no_grad():
        predicted = [torch.from_numpy(p["joints"]) for p in module.predict_step(batch, 0)]
    for mine, theirs in zip(predicted, generated(0.0)):
        torch.testing.assert_close(mine, theirs)
    warm_pointer = generated(None)
    assert any(a.shape != b.shape or not torch.allclose(a, b) for a, b in zip(predicted, warm_pointer))
