"""Fixtures of the SLURM tests: a private single-node Slurm cluster, started once per module."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

from .cluster import LocalSlurmCluster, missing_binaries


@pytest.fixture(scope="module")
def slurm_cluster(tmp_path_factory) -> LocalSlurmCluster:
    """A running cluster (2 CPUs on loopback); its daemons are stopped even when a test fails."""
    missing = missing_binaries()
    if missing:
        pytest.skip(
            f"Slurm is not installed (missing {', '.join(missing)}); "
            "apt-get install slurmctld slurmd slurm-client munge"
        )
    cluster = LocalSlurmCluster(tmp_path_factory.mktemp("slurm"))
    cluster.env["PYTHON"] = sys.executable  # the interpreter train.sbatch's srun starts
    # tests/ for --trainer.callbacks+=probes.NAME; the checkout's root, so that the jobs run this
    # checkout's rig_lightning even where another one is the installed (editable) package
    tests = Path(__file__).resolve().parents[1]
    paths = [str(tests), str(tests.parent), os.environ.get("PYTHONPATH")]
    cluster.env["PYTHONPATH"] = os.pathsep.join(filter(None, paths))
    try:
        cluster.start()
        yield cluster
    finally:
        cluster.stop()
