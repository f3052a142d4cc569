"""`rig-lightning fit ...`: bad configs fail at once, the quickstart runs end to end, a run folder
holds one run and a resume keeps its budget, W&B offline."""

from __future__ import annotations

import csv
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from rig_lightning.cli import RigLightningCLI, _flag, cli_main
from rig_lightning.training import warmup_cosine

REPO = Path(__file__).resolve().parents[1]


class Built(Exception):
    """Raised in place of building the model, data and trainer: the config got through."""


@pytest.fixture
def parse_only(monkeypatch):
    def refuse(self):
        raise Built

    monkeypatch.setattr(RigLightningCLI, "instantiate_classes", refuse)


def parser_error(args: list[str], capsys) -> str:
    """The message of a CLI call that must stop in the parser (exit status 2)."""
    with pytest.raises(SystemExit) as stopped:
        cli_main(args)
    assert stopped.value.code == 2
    message = capsys.readouterr().err
    assert "Traceback" not in message
    return message


@pytest.mark.parametrize(
    "override, named",
    [
        ("--data.shuffle_bufer=3", "shuffle_bufer"),  # unknown key
        ("--model.network.widht=32", "widht"),
        ("--data.batch_size=many", 'Parser key "data.batch_size"'),  # wrong type
        ("--model.network.use_normals=maybe", "use_normals"),
        ("--trainer.max_steps=1.5", "max_steps"),
        (
            "--model.loss_weights={skin: 0.5}",
            "Parser key \"model.loss_weights\": unknown loss terms ['skin']",
        ),
    ],
)
def test_unknown_keys_and_wrong_types_fail_in_the_parser(
    override, named, tmp_path, tiny_fit_args, parse_only, capsys
):
    assert named in parser_error(["fit", *tiny_fit_args(tmp_path, 2), override], capsys)


def test_an_unknown_key_in_a_config_file_is_named(tmp_path, tiny_fit_args, parse_only, capsys):
    config = tmp_path / "typo.yaml"
    config.write_text("trainer:\n  max_stepz: 3\n")
    message = parser_error(["fit", *tiny_fit_args(tmp_path, 2), "--config", str(config)], capsys)
    assert "max_stepz" in message


@pytest.mark.parametrize(
    "override, named",
    [
        (
            "--data.train=/no/such/dataset",
            "Parser key \"data.train\": shard '/no/such/dataset' does not exist",
        ),
        ("--data.val={shards}/val-000009.tar", "val-000009.tar' does not exist"),
        (
            "--data.train={shards}/train-{{000000..000009}}.tar",
            "train-000006.tar' does not exist",
        ),  # 6 shards
        ("--data.train=[{shards},/no/such/mix]", "'/no/such/mix' does not exist"),
        ("--data.train={empty}", "has no 'train' shards"),
        ("--data.train=null", 'Parser key "data.train": no train data given'),
    ],
)
def test_missing_shards_fail_in_the_parser_before_anything_is_built(
    override, named, tmp_path, synthetic_shards, tiny_fit_args, parse_only, capsys
):
    override = override.format(shards=synthetic_shards, empty=tmp_path)
    assert named in parser_error(["fit", *tiny_fit_args(tmp_path, 2), override], capsys)


def test_urls_pipes_and_splits_the_subcommand_does_not_read_are_not_checked(
    tmp_path, tiny_fit_args, parse_only
):
    remote = [
        "--data.train=https://example.com/train-{000000..000003}.tar",
        "--data.val=pipe:cat /no/such.tar",
    ]
    with pytest.raises(Built):
        cli_main(["fit", *tiny_fit_args(tmp_path, 2), *remote])
    with pytest.raises(Built):  # validate reads val only
        cli_main(["validate", *tiny_fit_args(tmp_path, 2), "--data.train=/no/such/dataset"])


def test_data_sizes_follow_the_network(tmp_path, tiny_fit_args):
    sizes = ["--model.network.num_points=32", "--model.network.max_joints=48"]
    cli = cli_main([*tiny_fit_args(tmp_path, 2), *sizes], run=False)
    assert (cli.datamodule.hparams.num_points, cli.datamodule.hparams.max_joints) == (32, 48)
    assert (cli.model.network.config.num_points, cli.model.network.config.max_joints) == (32, 48)


def test_quickstart_trains_and_prints_the_validation_metrics(tmp_path, tiny_fit_args, capsys):
    torch.set_num_threads(1)
    cli_main(["fit", *tiny_fit_args(tmp_path, 2)])
    lines = [line for line in capsys.readouterr().out.splitlines() if line.startswith("[validation]")]
    assert len(lines) == 1 and lines[0].startswith("[validation] epoch 0 step 2: loss ")
    printed = dict(item.rsplit(" ", 1) for item in lines[0].split(": ", 1)[1].split(", "))
    [log] = (tmp_path / "quickstart").glob("version_*/metrics.csv")
    [logged] = [row for row in csv.DictReader(log.open()) if row.get("val/cd_j2j")]
    for label, key in (
        ("CD-J2J", "val/cd_j2j"),
        ("random joints CD-J2J", "val/random_cd_j2j"),
        ("IoU", "val/iou"),
        ("skin L1 (points)", "val/skin_points_avg_l1"),
        ("loss", "val/loss"),
    ):
        assert float(printed[label]) == pytest.approx(float(logged[key]), abs=1e-4), label
    assert (tmp_path / "checkpoints" / "last.ckpt").is_file()


def test_wandb_logger_runs_offline_under_the_slurm_job_id(tmp_path, tiny_fit_args, clean_env):
    # WANDB_MODE is set for the child only: set in this process it would leak into later tests
    env = {
        **clean_env,
        "WANDB_MODE": "offline",
        "SLURM_JOB_ID": "4242",
        "WANDB_CONFIG_DIR": str(tmp_path / "wandb_config"),
        "WANDB_CACHE_DIR": str(tmp_path / "wandb_cache"),
    }
    args = [
        "fit",
        "--config",
        str(REPO / "configs" / "quickstart.yaml"),
        "--config",
        str(REPO / "configs" / "logger" / "wandb.yaml"),
        *tiny_fit_args(tmp_path, 2)[2:],
    ]
    done = subprocess.run(
        [sys.executable, "-m", "rig_lightning", *args],
        check=False,
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    [run] = (tmp_path / "wandb").glob("offline-run-*")
    assert run.name.endswith("-4242")  # a requeued job (same SLURM_JOB_ID) resumes this run
    assert list(run.glob("files/media/images/val/skeletons_*.png"))  # the picture of the epoch


@pytest.fixture(scope="module")
def used_run(tmp_path_factory, tiny_fit_args) -> Path:
    """A run folder after a 2-step fit (one validation, its checkpoints)."""
    torch.set_num_threads(1)
    run = tmp_path_factory.mktemp("used_run")
    cli_main(["fit", *tiny_fit_args(run, 2)])
    return run


def test_a_new_fit_into_a_used_run_folder_is_refused(used_run, tiny_fit_args, capsys):
    before = sorted(p.name for p in (used_run / "checkpoints").iterdir())
    message = parser_error(["fit", *tiny_fit_args(used_run, 2)], capsys)
    assert f"{used_run / 'checkpoints' / 'best-step=2.ckpt'}" in message and "last.ckpt" in message
    assert "Resume that run with --ckpt_path last" in message and "--trainer.default_root_dir=PATH" in message
    assert sorted(p.name for p in (used_run / "checkpoints").iterdir()) == before


def test_export_names_the_run_and_step_it_exports(used_run, tmp_path, capsys):
    from rig_lightning.__main__ import main

    assert (
        main(["export", "--ckpt", str(used_run / "checkpoints" / "last.ckpt"), "--out", str(tmp_path)]) == 0
    )
    assert f"(run {used_run}, step 2) -> {tmp_path}" in capsys.readouterr().out
    assert f"of the run in `{used_run}`" in (tmp_path / "README.md").read_text()


def test_a_resume_with_another_budget_is_refused_unless_asked_for(used_run, tiny_fit_args, tmp_path, capsys):
    message = parser_error(["fit", *tiny_fit_args(used_run, 4), "--ckpt_path", "last"], capsys)
    assert (
        "last.ckpt was trained with --trainer.max_steps=2; this command has --trainer.max_steps=4" in message
    )
    assert "--change_budget=true" in message
    # asked for: the run goes on to 4 steps, its learning rate on the schedule of 4 steps
    # (2 warmup steps: a 2-step schedule would have stayed at lr, a 4-step one ends at its floor)
    run = tmp_path / "run"
    shutil.copytree(used_run, run)
    cli = cli_main(["fit", *tiny_fit_args(run, 4), "--ckpt_path", "last", "--change_budget=true"])
    hp, scheduler = cli.model.hparams, cli.trainer.lr_scheduler_configs[0].scheduler
    assert cli.trainer.global_step == 4
    assert scheduler.get_last_lr()[0] == pytest.approx(
        hp.lr * warmup_cosine(4, hp.warmup_steps, 4, hp.min_lr_ratio)
    )
    assert warmup_cosine(4, hp.warmup_steps, 2, hp.min_lr_ratio) != warmup_cosine(
        4, hp.warmup_steps, 4, hp.min_lr_ratio
    )


def test_a_budget_is_named_as_it_is_typed():
    assert _flag("max_time", 3 * 86400 + 3723) == "--trainer.max_time=03:01:02:03"
    assert _flag("max_time", None) == "--trainer.max_time=null"
    assert _flag("warmup_steps", 100) == "--model.warmup_steps=100"
