"""configs/: the model files are the presets, and every experiment and group file parses."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import yaml

from rig_lightning.cli import cli_main
from rig_lightning.model.config import PRESETS

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
EXPERIMENTS = sorted(CONFIGS.glob("*.yaml"))
GROUP_FILES = sorted(
    path for group in ("data", "trainer", "logger") for path in (CONFIGS / group).glob("*.yaml")
)
PRESET_OF_EXPERIMENT = {
    "quickstart": "small",
    "synthetic_small": "small",
    "campaign": "small",
    "paper": "paper",
}
PRECISION_OF_ACCELERATOR = {"cpu": "32-true", "gpu": "bf16-mixed"}


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_model_file_is_the_preset_field_by_field(name):
    network = yaml.safe_load((CONFIGS / "model" / f"{name}.yaml").read_text())["network"]
    assert network == dataclasses.asdict(PRESETS[name])


def printed_config(configs: list[Path], shards: Path, capsys) -> dict:
    """The config `rig-lightning fit --config ... --print_config` prints, data paths overridden."""
    args = ["fit", *(f"--config={path}" for path in configs)]
    args += [f"--data.{split}={shards}" for split in ("train", "val", "test")] + ["--print_config"]
    with pytest.raises(SystemExit) as stopped:
        cli_main(args)
    assert stopped.value.code in (0, None)
    return yaml.safe_load(capsys.readouterr().out)


def test_every_experiment_has_a_known_preset():
    assert {path.stem for path in EXPERIMENTS} == set(PRESET_OF_EXPERIMENT)


@pytest.mark.parametrize("experiment", EXPERIMENTS, ids=lambda path: path.stem)
def test_experiment_parses_with_its_preset_and_precision(experiment, synthetic_shards, capsys):
    config = printed_config([experiment], synthetic_shards, capsys)
    assert config["model"]["network"] == dataclasses.asdict(PRESETS[PRESET_OF_EXPERIMENT[experiment.stem]])
    trainer = config["trainer"]
    assert trainer["precision"] == PRECISION_OF_ACCELERATOR[trainer["accelerator"]]
    callbacks = {callback["class_path"].rsplit(".", 1)[1] for callback in trainer["callbacks"]}
    assert {"ModelCheckpoint", "EMAWeightAveraging", "PrintValidationMetrics"} <= callbacks
    # averaging would round the diffusion schedule's constants (and its int64 timesteps): copy them
    (ema,) = [c for c in trainer["callbacks"] if c["class_path"].endswith("EMAWeightAveraging")]
    assert ema["init_args"]["use_buffers"] is False


def test_paper_recipe_runs_eight_gpus_per_node():
    trainer = yaml.safe_load((CONFIGS / "paper.yaml").read_text())["trainer"]
    assert (trainer["devices"], trainer["strategy"], trainer["precision"]) == (8, "ddp", "bf16-mixed")
    ablations = (CONFIGS / "paper.yaml").read_text()
    for switch in (
        "--model.network.joint_head=l2",
        "--model.network.use_normals=false",
        "--data.pose_probability=0",
    ):
        assert switch in ablations


@pytest.mark.parametrize("group_file", GROUP_FILES, ids=lambda path: f"{path.parent.name}/{path.stem}")
def test_group_file_composes_onto_the_quickstart(group_file, synthetic_shards, capsys):
    config = printed_config([CONFIGS / "quickstart.yaml", group_file], synthetic_shards, capsys)
    layer = yaml.safe_load(group_file.read_text())
    for section, values in layer.items():
        for key, value in values.items():
            if key not in ("train", "val", "test", "logger"):  # data paths are overridden
                assert config[section][key] == value, f"{section}.{key}"
    trainer = config["trainer"]
    if "precision" in layer.get("trainer", {}):
        assert trainer["precision"] == PRECISION_OF_ACCELERATOR[trainer["accelerator"]]
    if "logger" in layer.get("trainer", {}):
        assert trainer["logger"]["class_path"] == layer["trainer"]["logger"]["class_path"]


def test_wandb_logger_resumes_the_slurm_job_id(synthetic_shards, capsys, monkeypatch):
    wandb = CONFIGS / "logger" / "wandb.yaml"
    monkeypatch.setenv("SLURM_JOB_ID", "777")
    logger = printed_config([CONFIGS / "quickstart.yaml", wandb], synthetic_shards, capsys)["trainer"][
        "logger"
    ]
    assert (logger["init_args"]["id"], logger["init_args"]["resume"]) == ("777", "allow")
    monkeypatch.delenv("SLURM_JOB_ID")
    logger = printed_config([CONFIGS / "quickstart.yaml", wandb], synthetic_shards, capsys)["trainer"][
        "logger"
    ]
    assert logger["init_args"]["id"] is None  # outside SLURM W&B picks a new id
