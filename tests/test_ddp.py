"""A 2-process DDP fit on gloo on CPU, launched as `python -m rig_lightning fit` in a child
process (Lightning's DDP re-runs sys.argv: inside pytest that would re-run pytest), and its resume."""
from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path

import lightning as L
import pytest
import torch

REPO = Path(__file__).resolve().parents[1]


class RankProbe(L.Callback):
    """Writes what one rank did to `<default_root_dir>/rank<R>.json` (imported by the child
    processes as `test_ddp.RankProbe`: tests/ is on their PYTHONPATH)."""

    def __init__(self) -> None:
        self.record: dict = {"batches": 0}

    def on_train_start(self, trainer, pl_module):
        self.record.update(world_size=trainer.world_size, start_step=trainer.global_step)

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        self.record["batches"] += 1

    def on_validation_epoch_start(self, trainer, pl_module):
        self.record["val_shapes"] = 0

    def on_validation_batch_end(self, trainer, pl_module, outputs, batch, batch_idx, dataloader_idx=0):
        self.record["val_shapes"] += len(batch["points"])

    def on_validation_end(self, trainer, pl_module):
        if not trainer.sanity_checking:
            self.record["logged"] = {key: float(value) for key, value in trainer.callback_metrics.items()
                                     if key in ("val/num_shapes", "val/loss", "val/cd_j2j")}

    def on_train_end(self, trainer, pl_module):
        self.record["end_step"] = trainer.global_step
        self.record["weights_sum"] = float(sum(p.double().sum() for p in pl_module.network.parameters()))
        path = Path(trainer.default_root_dir) / f"rank{trainer.global_rank}.json"
        path.write_text(json.dumps(self.record))


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def ddp_fit(run_dir: Path, args: list[str], env: dict[str, str]) -> list[dict]:
    """Run a 2-rank CPU fit in a child process; the two ranks' records."""
    command = [sys.executable, "-m", "rig_lightning", "fit", *args,
               "--config", str(REPO / "configs" / "trainer" / "ddp_cpu.yaml"),
               "--trainer.callbacks+=test_ddp.RankProbe"]
    env = {**env, "MASTER_ADDR": "127.0.0.1", "MASTER_PORT": str(free_port())}
    done = subprocess.run(command, check=False, cwd=run_dir, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-4000:]
    return [json.loads((run_dir / f"rank{rank}.json").read_text()) for rank in (0, 1)]


@pytest.mark.slow
def test_two_rank_fit_steps_together_syncs_metrics_and_resumes(tmp_path, synthetic_shards, tiny_fit_args, clean_env):
    # two validation shards (one per rank) so that the ranks validate on different shapes
    val = f"--data.val={synthetic_shards}/train-{{000000..000001}}.tar"
    first = ddp_fit(tmp_path, [*tiny_fit_args(tmp_path, 2), val, "--model.generation_shapes=16"], clean_env)
    for record in first:
        assert (record["world_size"], record["start_step"], record["batches"], record["end_step"]) == (2, 0, 2, 2)
    assert first[0]["val_shapes"] > 0 and first[1]["val_shapes"] > 0
    # torchmetrics summed over both ranks: every rank logs the count of all shapes it did not see
    total = first[0]["val_shapes"] + first[1]["val_shapes"]
    assert first[0]["logged"]["val/num_shapes"] == first[1]["logged"]["val/num_shapes"] == total
    assert first[0]["logged"] == first[1]["logged"]
    assert first[0]["weights_sum"] == first[1]["weights_sum"]  # DDP kept the replicas equal
    checkpoint = torch.load(tmp_path / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=False)
    assert checkpoint["global_step"] == 2

    resumed = ddp_fit(tmp_path, [*tiny_fit_args(tmp_path, 4), val, "--ckpt_path=last"], clean_env)
    for record in resumed:
        assert (record["world_size"], record["start_step"], record["batches"], record["end_step"]) == (2, 2, 2, 4)
    assert resumed[0]["weights_sum"] == resumed[1]["weights_sum"]
