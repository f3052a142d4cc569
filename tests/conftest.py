"""Fixtures shared across the test folders: small real shard sets on disk, the options of a
seconds-long fit, and a clean environment for child processes."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def synthetic_shards(tmp_path_factory) -> Path:
    """A dataset directory of 48 procedural assets (every category), shards of 8 samples,
    with train/val/test splits: the same data the quickstart trains on, only fewer."""
    from data_tools.synth import run_synth

    out = tmp_path_factory.mktemp("synthetic")
    run_synth(out, num=48, seed=123, shard_size=8, workers=2)
    return out


@pytest.fixture(scope="session")
def tiny_fit_args(synthetic_shards):
    """`tiny_fit_args(run_dir, max_steps)`: options of `rig-lightning fit` (after the subcommand)
    that run configs/quickstart.yaml cut down to seconds: the tiny network on `synthetic_shards`,
    2 batches of 4 per epoch (a validation and a checkpoint after each), generation on 2 shapes
    with 5 sampling steps, every output under `run_dir`."""

    def args(run_dir: Path, max_steps: int) -> list[str]:
        return [
            "--config",
            str(REPO / "configs" / "quickstart.yaml"),
            "--model",
            str(REPO / "configs" / "model" / "tiny.yaml"),
            f"--data.train={synthetic_shards}",
            f"--data.val={synthetic_shards}",
            f"--data.test={synthetic_shards}",
            "--data.batch_size=4",
            "--data.num_workers=0",
            "--data.batches_per_epoch=2",
            "--model.generation_shapes=2",
            "--model.picture_shapes=1",
            "--model.warmup_steps=2",
            "--model.network.sampling_steps=5",
            f"--trainer.max_steps={max_steps}",
            "--trainer.max_time=null",
            "--trainer.log_every_n_steps=1",
            f"--trainer.default_root_dir={run_dir}",
            f"--trainer.logger.init_args.save_dir={run_dir}",
            "--trainer.enable_progress_bar=false",
            "--trainer.enable_model_summary=false",
        ]

    return args


@pytest.fixture
def clean_env() -> dict[str, str]:
    """The environment for a `python -m rig_lightning ...` child process: without what pytest,
    SLURM, W&B or a launcher set (Lightning would read it as a cluster or a rank), one thread,
    and tests/ on the import path (for callbacks defined in test modules)."""
    launcher = ("RANK", "LOCAL_RANK", "WORLD_SIZE", "NODE_RANK", "GROUP_RANK", "MASTER_ADDR", "MASTER_PORT")
    env = {
        key: value
        for key, value in os.environ.items()
        if key not in launcher and not key.startswith(("PYTEST_", "SLURM_", "PL_", "WANDB_"))
    }
    env["OMP_NUM_THREADS"] = "1"
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO / "tests"), os.environ.get("PYTHONPATH")]))
    return env


@pytest.fixture
def single_thread():
    """One intra-op thread for the test. Tensors of the tiny preset are small, and on a busy
    2-core machine two OpenMP threads that wait for each other made tiny-model generation ~50x
    slower (seconds instead of tenths). Used with `pytestmark = pytest.mark.usefixtures(...)`."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="module")
def tiny_model_dir(tmp_path_factory) -> Path:
    """An exported tiny network (random weights, seeded) with 5 sampling steps."""
    import torch

    from rig_lightning.model import RigAnything
    from rig_lightning.model_files import save_model

    torch.manual_seed(0)
    folder = tmp_path_factory.mktemp("model")
    save_model(RigAnything.from_preset("tiny", sampling_steps=5), folder)
    return folder


def pytest_sessionfinish(session, exitstatus):
    session.config.stash[_EXIT_STATUS] = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    """Once a test has used bpy (the [blender] extra), leave without the C++ exit handlers: bpy
    4.5's can deadlock (a file-closing thread's condition variable), hanging the run after its
    summary."""
    import sys

    if "bpy" in sys.modules and _EXIT_STATUS in config.stash:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(config.stash[_EXIT_STATUS])


_EXIT_STATUS = pytest.StashKey[int]()
