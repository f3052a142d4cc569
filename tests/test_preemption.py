"""The signal watchdog of `rig_lightning.preemption`: a process whose main thread never reaches
the point where the ranks act on a stop signal still ends, after the grace time or at once on a
second signal (the 2-rank stop itself: tests/test_ddp.py, tests/data/test_eval_loader.py)."""

from __future__ import annotations

import signal
import subprocess
import sys

import pytest

STUCK = """
import os, sys
from rig_lightning import preemption
preemption.STOP_GRACE_S = float(sys.argv[1])
preemption.RunSignals()._install()
print("ready", flush=True)
read, _ = os.pipe()
os.read(read, 1)  # the main thread never comes back: its handler notes the signal, nothing acts
"""


def stuck_process(grace_s: float) -> subprocess.Popen:
    child = subprocess.Popen(
        [sys.executable, "-c", STUCK, str(grace_s)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert child.stdout.readline() == "ready\n", child.stderr.read()
    return child


@pytest.mark.parametrize(
    "signals, grace_s, says",
    [
        ([signal.SIGTERM], 1.0, "did not stop within 1 s of"),
        # a second stop signal: no waiting for the grace time (two of the same kind sent at once
        # would merge into one, as the kernel keeps one pending signal of each kind; of two kinds,
        # either may be handled first)
        ([signal.SIGINT, signal.SIGTERM], 3600.0, "got a second"),
    ],
)
def test_a_stuck_process_ends_after_a_stop_signal(signals, grace_s, says):
    child = stuck_process(grace_s)
    try:
        for signum in signals:
            child.send_signal(signum)
        _, stderr = child.communicate(timeout=120)
    finally:
        if child.poll() is None:
            child.kill()
    ended_by = signal.Signals(child.returncode - 128)
    assert ended_by in signals and f"{says} {ended_by.name}; ending it now" in stderr
