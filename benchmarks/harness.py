"""What the network benchmarks share: best-of-rounds timing, the machine line, a working model.

Imported by the scripts of this folder (`python benchmarks/<script>.py` puts the folder on the
path); not part of the package.
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable
from datetime import date
from pathlib import Path

import torch
import yaml

from rig_lightning.model import RigAnything, RigAnythingConfig


def round_robin_best(items: dict[str, Callable[[], object]], rounds: int) -> dict[str, float]:
    """Best wall-clock seconds of each callable over `rounds` rounds that run every item once in
    turn. On a shared machine a busy spell then slows all items alike, and the minimum is the
    least disturbed run of each."""
    best = {name: float("inf") for name in items}
    for _ in range(rounds):
        for name, fn in items.items():
            start = time.perf_counter()
            fn()
            best[name] = min(best[name], time.perf_counter() - start)
    return best


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (the architecture where there is none)."""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine()


def machine() -> str:
    """One line naming the machine and software the figures come from."""
    return (
        f"{cpu_model()}, {os.cpu_count()} cores, {torch.get_num_threads()} torch threads, "
        f"python {platform.python_version()}, torch {torch.__version__}, {date.today()}"
    )


def load_average() -> str:
    """The 1/5/15-minute load averages: above the core count, other jobs shared the machine."""
    if not hasattr(os, "getloadavg"):
        return "load average: unknown"
    return "load average (1/5/15 min): " + " / ".join(f"{x:.1f}" for x in os.getloadavg())


def network_config(spec: str) -> RigAnythingConfig:
    """A preset name, optionally with fields replaced: "small" or
    "small:width=256,num_points=256" (values read as YAML scalars)."""
    preset, _, fields = spec.partition(":")
    overrides = dict(field.split("=", 1) for field in fields.split(",")) if fields else {}
    return RigAnythingConfig.from_preset(preset, **{k: yaml.safe_load(v) for k, v in overrides.items()})


def working_model(spec: str) -> RigAnything:
    """The network of `spec` (`network_config`) with random weights and its diffusion head's
    zero-initialised layers (AdaLN-Zero) given small random weights, so that generation makes
    real, varied joints."""
    torch.manual_seed(0)
    model = RigAnything(network_config(spec))
    for layer in getattr(model.joint_head, "zero_init_layers", list)():
        torch.nn.init.normal_(layer.weight, std=0.02)
    return model
