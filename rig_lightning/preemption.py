"""Signals that stop or save a run, acted on at a point that every rank agrees on.

A signal reaches each process on its own, wherever it is: in a training step, in a validation
batch, or in a collective that waits for the other ranks. Acting there lets one rank enter a
collective that the others never reach, and the job hangs: Lightning saves its SLURM checkpoint
inside the signal handler (under DDP one rank then waits in the checkpoint's barrier while another
waits in the gradient all-reduce, with no checkpoint; seen with Lightning 2.6), and its SIGTERM
handler runs a broadcast. Here a handler only notes the signal. The ranks share their notes in
one all-reduce after every training batch and before every validation or test batch
(`SIGNALS.agree`: `RunSignals` and `RigDataModule`'s evaluation loader call it) and act together:

- SIGINT (Ctrl-C) or SIGTERM: a validation or test in progress ends (its partial metrics are not
  logged), and every rank exits with status 128 + the signal's number.
- SLURM's requeue signal (`--signal=SIGUSR1@90`, when Lightning's `SLURMEnvironment` auto-requeues):
  a validation in progress ends (its metrics are not logged, and the EMA callback has swapped the
  trained weights back), every rank saves `hpc_ckpt_N.ckpt`, rank 0 requeues the job, and every
  rank exits (status 0). The requeued job resumes from that checkpoint (train.sbatch passes it).

Python runs signal handlers in the main thread only, between bytecodes, so a rank stuck in a
collective whose peer is gone would never act. A watchdog thread, woken by the signal itself
(`signal.set_wakeup_fd`), ends the process `STOP_GRACE_S` seconds after a stop signal that was not
acted on, and at once on a second stop signal.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import threading
import time

import lightning as L
import torch
from lightning.fabric.plugins.environments import SLURMEnvironment
from lightning.pytorch.strategies import Strategy
from lightning.pytorch.utilities import rank_zero_info, rank_zero_warn

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
STOP_GRACE_S = 45.0  # for a step or a validation batch and the exit; "ended within a minute"


class SignalNotes:
    """The signals this process got, and what the ranks agreed on (one instance: `SIGNALS`)."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.noted_stop = 0  # the stop signal this rank got (0: none)
        self.noted_save = False  # this rank got the requeue signal
        self.stop = 0  # agreed: a stop signal that some rank got
        self.save = False  # agreed: some rank got the requeue signal

    @property
    def pending(self) -> bool:
        """The ranks agreed to stop or to save the run (the same answer on every rank)."""
        return bool(self.stop) or self.save

    def agree(self, strategy: Strategy | None, *flags: bool) -> list[bool]:
        """`flags` or-ed over the ranks, in one all-reduce that also shares the signal notes (the
        result is in `stop`, `save`, `pending`). Every rank must call it at the same points."""
        values = torch.tensor([*flags, self.noted_stop, self.noted_save], dtype=torch.int64)
        if strategy is not None and getattr(strategy, "world_size", 1) > 1:
            values = strategy.reduce(values.to(strategy.root_device), reduce_op="max").cpu()
        *agreed, stop, save = values.tolist()
        self.stop, self.save = self.stop or stop, self.save or bool(save)
        return [bool(flag) for flag in agreed]


SIGNALS = SignalNotes()


def slurm_job_id() -> str:
    """The id `scontrol requeue` takes: `ARRAYJOB_TASK` for an array task, else the job id."""
    array_job = os.environ.get("SLURM_ARRAY_JOB_ID")
    if array_job is not None:
        return f"{array_job}_{os.environ['SLURM_ARRAY_TASK_ID']}"
    return os.environ["SLURM_JOB_ID"]


class RunSignals(L.Callback):
    """Notes SIGINT, SIGTERM and (fitting under SLURM auto-requeue) the requeue signal, and acts on
    them when the ranks agree (see the module docstring). `rig-lightning` adds it to every trainer.

    Lightning installs its own handlers after `setup` and `on_fit_start`; these replace them from
    the next hook (sanity check, train, validation or test start) until `teardown`.
    """

    def __init__(self) -> None:
        self._requeue_signal: int | None = None
        self._previous: dict[int, object] = {}
        self._watchdog: _Watchdog | None = None

    def setup(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        SIGNALS.reset()
        environment = getattr(trainer.strategy, "cluster_environment", None)
        if stage == "fit" and isinstance(environment, SLURMEnvironment) and environment.auto_requeue:
            environment.auto_requeue = False  # so Lightning installs no requeue handler of its own
            self._requeue_signal = environment.requeue_signal

    def _install(self) -> None:
        if self._previous or threading.current_thread() is not threading.main_thread():
            return
        signums = [*STOP_SIGNALS, *([self._requeue_signal] if self._requeue_signal is not None else [])]
        self._previous = {signum: signal.signal(signum, self._note) for signum in signums}
        self._watchdog = _Watchdog()
        self._watchdog.start()

    def _note(self, signum: int, frame) -> None:
        if signum == self._requeue_signal:
            SIGNALS.noted_save = True
        else:
            SIGNALS.noted_stop = signum

    def on_sanity_check_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._install()

    def on_train_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._install()

    def on_validation_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._install()

    def on_test_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._install()

    def on_train_batch_end(self, trainer: L.Trainer, pl_module, outputs, batch, batch_idx: int) -> None:
        SIGNALS.agree(trainer.strategy)
        self._act(trainer)

    def on_validation_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._act(trainer)  # after the EMA callback swapped the trained weights back

    def on_test_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._act(trainer)

    def _act(self, trainer: L.Trainer) -> None:
        if not SIGNALS.pending:
            return
        if SIGNALS.save:
            self._save_and_requeue(trainer)
        if SIGNALS.stop:
            rank_zero_info(f"{signal.Signals(SIGNALS.stop).name} received: every rank stops here")
        # an exception, so that nothing runs after the checkpoint (no validation, no other save)
        raise SystemExit(128 + SIGNALS.stop if SIGNALS.stop else 0)

    def _save_and_requeue(self, trainer: L.Trainer) -> None:
        # the same file name and folder Lightning restores from (hpc_ckpt_<highest + 1>.ckpt)
        path = trainer._checkpoint_connector.hpc_save_path(trainer.default_root_dir)
        trainer.save_checkpoint(path)  # every rank: it ends in a barrier, which all ranks reach here
        if not trainer.is_global_zero:
            return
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

    def _uninstall(self, keep_watchdog: bool = False) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous = {}
        if self._watchdog is not None and not keep_watchdog:
            self._watchdog.close()
            self._watchdog = None

    def teardown(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        self._uninstall()
        self._requeue_signal = None

    def on_exception(
        self, trainer: L.Trainer, pl_module: L.LightningModule, exception: BaseException
    ) -> None:
        # Lightning calls no teardown after an exception; a stop keeps its deadline until the exit
        self._uninstall(keep_watchdog=bool(SIGNALS.noted_stop))


class _Watchdog(threading.Thread):
    """Ends the process `STOP_GRACE_S` after a stop signal the main thread has not acted on, or
    at once on a second one. The signal's number reaches it through the wakeup fd at once, even
    while the main thread is stuck in a collective."""

    def __init__(self) -> None:
        super().__init__(name="rig-lightning-signals", daemon=True)
        self._reader, self._writer = socket.socketpair()
        self._writer.setblocking(False)
        self._previous_fd = signal.set_wakeup_fd(self._writer.fileno(), warn_on_full_buffer=False)

    def run(self) -> None:
        first, deadline = 0, None
        while True:
            self._reader.settimeout(None if deadline is None else max(0.0, deadline - time.monotonic()))
            try:
                received = self._reader.recv(64)
            except TimeoutError:
                _exit_now(first, f"did not stop within {STOP_GRACE_S:.0f} s of")
            except OSError:
                return
            if not received:
                return  # `close`
            for signum in received:
                if signum not in STOP_SIGNALS:
                    continue
                if first:
                    _exit_now(signum, "got a second")
                first, deadline = signum, time.monotonic() + STOP_GRACE_S

    def close(self) -> None:
        """Stop watching (main thread only): the wakeup fd goes back to what it was."""
        signal.set_wakeup_fd(self._previous_fd)
        self._writer.close()  # the reader sees the end of the stream
        self.join(timeout=5)
        self._reader.close()


def _exit_now(signum: int, what: str) -> None:
    os.write(
        2,
        f"rig-lightning: process {os.getpid()} {what} {signal.Signals(signum).name}; ending it now\n".encode(),
    )
    os._exit(128 + signum)
