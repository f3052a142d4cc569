"""slurm/train.sbatch on a real (private, single-node) Slurm cluster: a 2-task DDP fit on gloo,
then the preemption path with one validation shard for the two tasks: SIGUSR1 while both are
validating -> hpc_ckpt_1.ckpt -> requeue -> the job resumes from it."""

from __future__ import annotations

import csv
import time
from pathlib import Path

import pytest
import torch
import yaml

REPO = Path(__file__).resolve().parents[2]
SBATCH = REPO / "slurm" / "train.sbatch"

pytestmark = pytest.mark.slow


def sbatch_options(workdir: Path) -> list[str]:
    """Two CPU tasks on the one node; the job runs in `workdir` and appends its log to job.out."""
    return [
        "--ntasks-per-node=2",
        "--cpus-per-task=1",
        f"--chdir={workdir}",
        f"--output={workdir / 'job.out'}",
    ]


def fit_args(shards: Path, workdir: Path, steps: int, validate_every: int | None = None) -> list[str]:
    """train.sbatch's CONFIG and overrides: the quickstart made tiny, `steps` steps of DDP on gloo,
    a CSV row per step under workdir/logs/quickstart/version_N. Without `validate_every`, no
    validation; with it, a validation of one shard of 8 shapes every that many steps, in batches of
    one, the run folder's first one held until the tasks' signal by `probes.SignalledValidation`."""
    if validate_every is None:
        data = ["--data.val=null", "--data.batch_size=2", f"--data.batches_per_epoch={steps}"]
    else:
        data = [
            f"--data.val={shards}/train-000000.tar",
            "--data.batch_size=1",
            f"--data.batches_per_epoch={validate_every}",
            "--model.generation_shapes=2",
            "--model.picture_shapes=0",
            "--model.network.sampling_steps=5",
            "--trainer.callbacks+=probes.SignalledValidation",
        ]
    return [
        str(REPO / "configs" / "quickstart.yaml"),
        "--model",
        str(REPO / "configs" / "model" / "tiny.yaml"),
        f"--data.train={shards}",
        "--data.test=null",
        *data,
        "--data.num_workers=0",
        f"--trainer.max_steps={steps}",
        "--trainer.accelerator=cpu",
        "--trainer.strategy=ddp",
        "--trainer.precision=32-true",
        "--trainer.enable_progress_bar=false",
        "--trainer.log_every_n_steps=1",
        f"--trainer.logger.init_args.save_dir={workdir / 'logs'}",
        "--trainer.logger.init_args.flush_logs_every_n_steps=1",
    ]


def version_dir(workdir: Path, version: int) -> Path:
    """The logger's folder of the job's `version`-th run (a requeued job is a second run)."""
    return workdir / "logs" / "quickstart" / f"version_{version}"


def run_dir(workdir: Path, job: str) -> Path:
    """train.sbatch's default run folder (the trainer's default_root_dir): hpc and other checkpoints."""
    return workdir / "runs" / "slurm" / f"rig_lightning-{job}"


def csv_rows(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def global_step(checkpoint: Path) -> int:
    return torch.load(checkpoint, map_location="cpu", weights_only=False)["global_step"]


def job_fields(cluster, job: str) -> dict[str, str]:
    """`scontrol show job` as a dict (JobState, ExitCode, Restarts, ...)."""
    shown = cluster.run("scontrol", "show", "job", "--oneliner", job).stdout
    return dict(field.split("=", 1) for field in shown.split() if "=" in field)


ACTIVE = ("PENDING", "CONFIGURING", "RUNNING", "COMPLETING", "REQUEUED")
STALL_S = 600  # a job that writes nothing to its log or CSV for this long is taken as hung
LIMIT_S = 1200  # the longest one wait may take (about 3 times a step of this test on 2 loaded cores)


def job_output(workdir: Path) -> str:
    log = workdir / "job.out"
    return log.read_text() if log.exists() else ""


def job_progress(workdir: Path) -> int:
    """Bytes the job has written to its log and CSV files: grows while it does anything."""
    files = [workdir / "job.out", *(workdir / "logs").glob("*/version_*/metrics.csv")]
    return sum(f.stat().st_size for f in files if f.exists())


def wait_on_job(cluster, job: str, workdir: Path, condition, what: str) -> None:
    """Poll `condition()` for as long as the job makes progress, so that the wait adapts to the
    machine's load: fails, with the job's log, when the job ended first, when its log and CSV files
    have not grown for STALL_S (a hang), and after LIMIT_S in all."""
    start = changed = time.monotonic()
    size = job_progress(workdir)
    while not condition():
        state = job_fields(cluster, job)["JobState"]
        if state not in ACTIVE and not condition():
            raise AssertionError(f"job {job} ended ({state}) before {what}\n{job_output(workdir)[-4000:]}")
        now, grown = time.monotonic(), job_progress(workdir)
        if grown != size:
            size, changed = grown, now
        if now - changed > STALL_S or now - start > LIMIT_S:
            why = f"no new log line for {STALL_S} s" if now - changed > STALL_S else f"over {LIMIT_S} s"
            raise AssertionError(
                f"job {job}: {why} waiting for {what}\n{job_output(workdir)[-4000:]}\n{cluster.log_tails()}"
            )
        time.sleep(1.0)


def job_ended(cluster, job: str) -> bool:
    return job_fields(cluster, job)["JobState"] not in ACTIVE


@pytest.fixture(scope="module")
def two_step_job(slurm_cluster, synthetic_shards, tmp_path_factory):
    """(workdir, job id, job log) of a finished job: 2 steps on 2 DDP tasks."""
    workdir = tmp_path_factory.mktemp("two_step_job")
    job = slurm_cluster.run(
        "sbatch",
        "--parsable",
        *sbatch_options(workdir),
        str(SBATCH),
        *fit_args(synthetic_shards, workdir, steps=2),
    ).stdout.strip()
    wait_on_job(slurm_cluster, job, workdir, lambda: job_ended(slurm_cluster, job), "the job to end")
    log = job_output(workdir)
    fields = job_fields(slurm_cluster, job)
    assert (fields["JobState"], fields["ExitCode"]) == ("COMPLETED", "0:0"), log
    return workdir, job, log


@pytest.mark.timeout(LIMIT_S + 600)  # with the module's set-up: data, cluster, job
def test_sbatch_runs_a_two_task_ddp_fit(two_step_job):
    workdir, job, log = two_step_job
    # both srun tasks joined one process group of two
    assert "Initializing distributed: GLOBAL_RANK: 0, MEMBER: 1/2" in log
    assert "Initializing distributed: GLOBAL_RANK: 1, MEMBER: 2/2" in log
    assert "distributed_backend=gloo" in log
    assert global_step(run_dir(workdir, job) / "checkpoints" / "last.ckpt") == 2
    # the allocation, not the config, set devices and nodes; the run folder is keyed on the job id
    trainer = yaml.safe_load((version_dir(workdir, 0) / "config.yaml").read_text())["trainer"]
    assert (str(trainer["devices"]), trainer["num_nodes"]) == ("2", 1)  # devices: int or str
    assert trainer["default_root_dir"] == f"runs/slurm/rig_lightning-{job}"


@pytest.mark.timeout(3 * LIMIT_S)
def test_sigusr1_while_validating_writes_hpc_checkpoint_and_the_requeued_job_resumes_from_it(
    slurm_cluster, synthetic_shards, two_step_job, tmp_path
):
    steps = 10  # from step 2 on, a validation every 4 steps: the first one is signalled
    # the job continues the 2-step job (to a longer budget, on purpose); once requeued it must take
    # its own hpc checkpoint instead (train.sbatch adds that --ckpt_path)
    earlier = run_dir(two_step_job[0], two_step_job[1]) / "checkpoints" / "last.ckpt"
    job = slurm_cluster.run(
        "sbatch",
        "--parsable",
        *sbatch_options(tmp_path),
        str(SBATCH),
        *fit_args(synthetic_shards, tmp_path, steps, validate_every=4),
        f"--ckpt_path={earlier}",
        "--change_budget=true",
    ).stdout.strip()
    folder = run_dir(tmp_path, job)
    markers = [folder / f"validating{rank}" for rank in (0, 1)]
    wait_on_job(
        slurm_cluster,
        job,
        tmp_path,
        lambda: all(marker.exists() for marker in markers),
        "both tasks to validate",
    )
    # as SLURM does 90 s before the time limit (--signal=SIGUSR1@90): to the tasks, not the batch shell
    slurm_cluster.run("scancel", "--signal=USR1", job)
    # the checkpoint is written before the requeue: once the job is pending, the file is complete
    wait_on_job(
        slurm_cluster,
        job,
        tmp_path,
        lambda: job_fields(slurm_cluster, job)["JobState"] == "PENDING",
        "the job to be requeued",
    )
    hpc = folder / "hpc_ckpt_1.ckpt"
    saved = global_step(hpc)
    first = csv_rows(version_dir(tmp_path, 0) / "metrics.csv")
    # saved inside the validation: at the step that validation began, which logged nothing
    assert saved == 1 + max(int(row["step"]) for row in first if row.get("train/loss"))
    assert 2 < saved < steps and not [row for row in first if row.get("val/loss")]
    assert not (folder / "checkpoints").exists()  # no checkpoint of the cut validation
    # a requeued job may start only ~2 minutes later; let it start now
    slurm_cluster.run("scontrol", "update", f"JobId={job}", "StartTime=now")
    wait_on_job(
        slurm_cluster, job, tmp_path, lambda: job_ended(slurm_cluster, job), "the requeued job to finish"
    )
    fields = job_fields(slurm_cluster, job)
    log = (tmp_path / "job.out").read_text()
    assert (fields["JobState"], fields["ExitCode"], fields["Restarts"]) == ("COMPLETED", "0:0", "1"), log
    assert f"Restored all states from the checkpoint at {earlier}" in log
    assert f"Saved {hpc.relative_to(tmp_path)} and requeued SLURM job {job}" in log
    assert f"Restored all states from the checkpoint at {hpc.relative_to(tmp_path)}" in log
    # the resumed run trained only the steps that were left, validated, and ended at max_steps
    resumed = csv_rows(version_dir(tmp_path, 1) / "metrics.csv")
    assert len([row for row in resumed if row.get("train/loss")]) == steps - saved
    assert [row for row in resumed if row.get("val/loss")]
    assert global_step(folder / "checkpoints" / "last.ckpt") == steps
