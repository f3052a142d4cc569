"""Fits and tests on 2 and 3 gloo ranks on CPU, launched as `python -m rig_lightning ...` in a
child process (Lightning's DDP re-runs sys.argv: inside pytest that would re-run pytest): the
steps and metrics of several ranks, fewer validation samples than ranks, and SIGTERM."""

from __future__ import annotations

import csv
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import webdataset as wds

from rig_lightning.cli import cli_main

REPO = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow
# one child's bound: a 2-rank fit of the tiny network takes under a minute on 2 idle cores and
# over 10 minutes under nice 19 beside a training run that holds both
CHILD_LIMIT_S = 2400


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def ddp_command(subcommand: str, args: list[str], ranks: int) -> list[str]:
    return [
        sys.executable,
        "-m",
        "rig_lightning",
        subcommand,
        *args,
        "--config",
        str(REPO / "configs" / "trainer" / "ddp_cpu.yaml"),
        f"--trainer.devices={ranks}",
        "--trainer.callbacks+=probes.RankProbe",
    ]


def ddp_env(env: dict[str, str]) -> dict[str, str]:
    return {**env, "MASTER_ADDR": "127.0.0.1", "MASTER_PORT": str(free_port())}


def start_ranks(
    subcommand: str, args: list[str], env: dict[str, str], ranks: int, run_dir: Path
) -> subprocess.Popen:
    """Rank 0 in a child process of its own process group (Lightning starts the other ranks from it)."""
    return subprocess.Popen(
        ddp_command(subcommand, args, ranks),
        cwd=run_dir,
        env=ddp_env(env),
        text=True,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )


def end_ranks(child: subprocess.Popen) -> None:
    """Kill whatever of the ranks' process group is left: the other ranks outlive a killed rank 0."""
    try:
        os.killpg(child.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def ddp_run(
    run_dir: Path, args: list[str], env: dict[str, str], subcommand: str = "fit", ranks: int = 2
) -> list[dict]:
    """Run `subcommand` on `ranks` CPU ranks in a child process; the ranks' records (probes.RankProbe)."""
    child = start_ranks(subcommand, args, env, ranks, run_dir)
    try:
        _, stderr = child.communicate(timeout=CHILD_LIMIT_S)
    finally:
        end_ranks(child)
    assert child.returncode == 0, stderr[-4000:]
    return [json.loads((run_dir / f"rank{rank}.json").read_text()) for rank in range(ranks)]


def shard_of(source: Path, count: int, path: Path) -> Path:
    """A shard holding the first `count` samples of `source`."""
    samples = list(wds.WebDataset(str(source), shardshuffle=False, empty_check=False))[:count]
    with wds.TarWriter(str(path)) as writer:
        for sample in samples:
            writer.write(
                {key: value for key, value in sample.items() if key == "__key__" or not key.startswith("__")}
            )
    return path


def assert_same_metrics(got: dict[str, float], expected: dict[str, float]) -> None:
    assert got.keys() == expected.keys()
    for key, value in expected.items():  # float64 sums over the shapes, in another order
        assert got[key] == pytest.approx(value, rel=1e-6, abs=1e-9), key


def test_two_rank_fit_steps_together_syncs_metrics_and_resumes(
    tmp_path, synthetic_shards, tiny_fit_args, clean_env
):
    # two validation shards (one per rank) so that the ranks validate on different shapes
    val = f"--data.val={synthetic_shards}/train-{{000000..000001}}.tar"
    first = ddp_run(tmp_path, [*tiny_fit_args(tmp_path, 2), val, "--model.generation_shapes=16"], clean_env)
    for record in first:
        assert (record["world_size"], record["start_step"], record["batches"], record["end_step"]) == (
            2,
            0,
            2,
            2,
        )
    assert first[0]["val_shapes"] > 0 and first[1]["val_shapes"] > 0
    # torchmetrics summed over both ranks: every rank logs the count of all shapes it did not see
    total = first[0]["val_shapes"] + first[1]["val_shapes"]
    assert first[0]["logged"]["val/num_shapes"] == first[1]["logged"]["val/num_shapes"] == total
    assert first[0]["logged"] == first[1]["logged"]
    assert first[0]["weights_sum"] == first[1]["weights_sum"]  # DDP kept the replicas equal
    checkpoint = torch.load(tmp_path / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=False)
    assert checkpoint["global_step"] == 2

    resumed = ddp_run(
        tmp_path, [*tiny_fit_args(tmp_path, 4), val, "--ckpt_path=last", "--change_budget=true"], clean_env
    )
    for record in resumed:
        assert (record["world_size"], record["start_step"], record["batches"], record["end_step"]) == (
            2,
            2,
            2,
            4,
        )
    assert resumed[0]["weights_sum"] == resumed[1]["weights_sum"]


def test_ranks_without_validation_or_test_samples_finish_with_one_process_metrics(
    tmp_path, synthetic_shards, tiny_fit_args, clean_env
):
    """One validation sample for 2 ranks (the docs' small data makes one validation shard),
    two test samples for 3 ranks; batches of one shape, so that a shape is rigged the same way
    whatever else its batch holds."""
    val = shard_of(synthetic_shards / "val-000000.tar", 1, tmp_path / "one-val.tar")
    test = shard_of(synthetic_shards / "test-000000.tar", 2, tmp_path / "two-test.tar")

    def args(run: Path) -> list[str]:
        return [
            *tiny_fit_args(run, 2),
            f"--data.val={val}",
            f"--data.test={test}",
            "--data.batch_size=1",
            "--model.generation_shapes=8",
        ]

    fit = ddp_run(tmp_path, args(tmp_path), clean_env)
    assert [record["val_shapes"] for record in fit] == [1, 0]
    assert fit[0]["logged"] == fit[1]["logged"] and fit[0]["logged"]["val/num_shapes"] == 1
    last = tmp_path / "checkpoints" / "last.ckpt"
    tested = ddp_run(tmp_path, [*args(tmp_path), f"--ckpt_path={last}"], clean_env, "test", ranks=3)
    assert [record["test_shapes"] for record in tested] == [1, 1, 0] and tested[0]["world_size"] == 3
    assert tested[0]["logged"] == tested[1]["logged"] == tested[2]["logged"]

    torch.set_num_threads(1)
    one = tmp_path / "one_process"
    validated = cli_main(["validate", *args(one), f"--ckpt_path={last}"]).trainer.callback_metrics
    assert_same_metrics(fit[0]["logged"], {k: float(v) for k, v in validated.items() if k.startswith("val/")})
    single_test = cli_main(["test", *args(one), f"--ckpt_path={last}"]).trainer.callback_metrics
    assert_same_metrics(
        tested[0]["logged"], {k: float(v) for k, v in single_test.items() if k.startswith("test/")}
    )
    assert tested[0]["logged"]["test/num_shapes"] == 2


def wait_for(condition, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(0.2)


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    return state != "Z"


@pytest.mark.timeout(CHILD_LIMIT_S + 600)
def test_sigterm_during_validation_ends_every_rank(tmp_path, synthetic_shards, tiny_fit_args, clean_env):
    # one validation shard of 8 shapes, 4 per rank, each batch (of one) held 2 s by SlowValidation
    args = [
        *tiny_fit_args(tmp_path, 4),
        f"--data.val={synthetic_shards}/train-000000.tar",
        "--data.batch_size=1",
        "--trainer.callbacks+=probes.SlowValidation",
    ]
    child = start_ranks("fit", args, clean_env, 2, tmp_path)
    markers = [tmp_path / f"validating{rank}" for rank in (0, 1)]
    try:
        wait_for(
            lambda: all(marker.exists() for marker in markers),
            CHILD_LIMIT_S,
            "both ranks to start validating",
        )
        pids = [int(marker.read_text()) for marker in markers]
        assert pids[0] == child.pid
        child.send_signal(signal.SIGTERM)  # to rank 0 only, as `kill PID` does
        _, stderr = child.communicate(timeout=600)  # the ranks' agreement, within the watchdog's 45 s
        wait_for(lambda: not alive(pids[1]), 300, "rank 1 to end")
    finally:
        end_ranks(child)
    assert child.returncode == 128 + signal.SIGTERM, stderr[-4000:]
    assert "SIGTERM received: every rank stops here" in stderr
    [log] = (tmp_path / "quickstart").glob("version_*/metrics.csv")
    assert not [
        row for row in csv.DictReader(log.open()) if row.get("val/loss")
    ]  # the cut pass is not logged
    assert not (tmp_path / "checkpoints").exists()  # nor checkpointed
