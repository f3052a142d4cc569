"""`SlurmPreemption`: SLURM's requeue signal handled at a training step that every rank agrees on.

Lightning's own handling (`SLURMEnvironment(auto_requeue=True)`) saves `hpc_ckpt_N.ckpt` inside
the signal handler, wherever each process happens to be. Under DDP one rank can take the signal
while the other already waits in the step's gradient all-reduce; the first then enters the
checkpoint's barrier, the two collectives never match, and the job hangs until SLURM kills it,
with no checkpoint (seen with gloo on 2 CPU tasks, Lightning 2.6). Here the handler only
notes the signal. After each training batch the ranks combine their notes (one all-reduce of a
flag); if any rank got the signal, all of them save the checkpoint together, rank 0 requeues the
job, and training stops. The requeued job restores the newest `hpc_ckpt_N.ckpt` in its
`default_root_dir` (Lightning does that when no `ckpt_path` is given), as before.
"""
from __future__ import annotations

import os
import signal
import subprocess

import lightning as L
from lightning.fabric.plugins.environments import SLURMEnvironment
from lightning.pytorch.utilities import rank_zero_info, rank_zero_warn


def slurm_job_id() -> str:
    """The id `scontrol requeue` takes: `ARRAYJOB_TASK` for an array task, else the job id."""
    array_job = os.environ.get("SLURM_ARRAY_JOB_ID")
    if array_job is not None:
        return f"{array_job}_{os.environ['SLURM_ARRAY_TASK_ID']}"
    return os.environ["SLURM_JOB_ID"]


class SlurmPreemption(L.Callback):
    """Takes over SLURM auto-requeue from Lightning in multi-process runs (no effect elsewhere:
    with one process Lightning's handler has no collective to deadlock on).

    The check runs after every training batch, so the signal's lead time (`--signal=SIGUSR1@90`)
    must cover the rest of a step, a validation pass that may be running, and the save.
    """

    def __init__(self) -> None:
        self.signalled = False
        self._signum: int | None = None
        self._previous_handler = None

    def on_fit_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        environment = getattr(trainer.strategy, "cluster_environment", None)
        if not isinstance(environment, SLURMEnvironment) or not environment.auto_requeue:
            return
        # Lightning installs its handlers after on_fit_start, and none for SIGUSR1 once this is off
        environment.auto_requeue = False
        self._signum = environment.requeue_signal
        self._previous_handler = signal.signal(self._signum, self._note_signal)

    def _note_signal(self, signum, frame) -> None:
        self.signalled = True

    def on_train_batch_end(self, trainer: L.Trainer, pl_module, outputs, batch, batch_idx: int) -> None:
        if self._signum is None or not trainer.strategy.reduce_boolean_decision(self.signalled, all=False):
            return
        # the same file name and folder Lightning restores from (hpc_ckpt_<highest + 1>.ckpt)
        path = trainer._checkpoint_connector.hpc_save_path(trainer.default_root_dir)
        trainer.save_checkpoint(path)  # every rank: it ends in a barrier, which all ranks reach here
        if trainer.is_global_zero:
            job = slurm_job_id()
            try:
                done = subprocess.run(["scontrol", "requeue", job], check=False, capture_output=True, text=True)
                error = (done.stderr.strip() or f"exit {done.returncode}") if done.returncode else None
            except OSError as failure:  # no scontrol on this node
                error = str(failure)
            if error is None:
                rank_zero_info(f"Saved {path} and requeued SLURM job {job}")
            else:
                rank_zero_warn(f"Saved {path}; requeueing SLURM job {job} failed: {error}")
        trainer.should_stop = True  # no step after the checkpoint: SLURM ends the job anyway

    def teardown(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        if self._signum is not None:
            signal.signal(self._signum, self._previous_handler)
            self._signum = None
        self.signalled = False
