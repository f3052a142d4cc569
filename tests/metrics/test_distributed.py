"""The metric classes under DDP: two gloo processes give the one-process result.

Started with torch.multiprocessing + init_process_group("gloo") (not Lightning's DDP, which
re-runs pytest). Each rank updates on its own uneven share of the batches, one case leaves rank 1
with no batch at all, and every rank's compute() must equal one process updating on everything.
"""

import datetime
import json
import socket
import time
from pathlib import Path

import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from rig_lightning.metrics import ConnectivityMetrics, SkeletonMetrics, SkinningMetrics

from .skeletons import random_shape, random_weights

WORLD_SIZE = 2
TIMEOUT_S = 120
# Batch index ranges of each rank, per case: uneven counts and sizes, and an idle rank.
SPLITS = {
    "uneven": [[(0, 3), (3, 4), (4, 5)], [(5, 7)]],
    "idle_rank": [[(0, 4), (4, 7)], []],
}


def _data():
    """The same seven shapes in every process (a shape without predicted joints among them)."""
    generator = torch.Generator().manual_seed(0)
    sizes = [(6, 5), (0, 4), (3, 3), (8, 10), (1, 2), (5, 5), (12, 7)]
    skeletons = [random_shape(generator, p, g) for p, g in sizes]
    weights = [random_weights(generator, 20 + 5 * i, g) for i, (_, g) in enumerate(sizes)]
    return skeletons, weights


def _batches(items, start, stop):
    return list(map(list, zip(*items[start:stop])))


def _results(ranges):
    """compute() of each metric class after updating on the given batch ranges."""
    skeletons, weights = _data()
    skeleton, connectivity, skinning = SkeletonMetrics(), ConnectivityMetrics(), SkinningMetrics()
    for start, stop in ranges:
        skeleton.update(*_batches(skeletons, start, stop))
        _, _, gj, gp, _ = _batches(skeletons, start, stop)
        # predicted parents: odd joints re-hung from the root (still a tree)
        connectivity.update([torch.where(torch.arange(len(p)) % 2 == 1, 0, p) for p in gp], gj, gp)
        skinning.update(*_batches(weights, start, stop))
    return {
        "skeleton": skeleton.compute(),
        "connectivity": connectivity.compute(),
        "skinning": skinning.compute(),
    }


def _worker(rank, port, out_dir):
    torch.set_num_threads(1)
    dist.init_process_group(
        "gloo",
        init_method=f"tcp://127.0.0.1:{port}",
        rank=rank,
        world_size=WORLD_SIZE,
        timeout=datetime.timedelta(seconds=60),
    )
    try:
        results = {case: _results(split[rank]) for case, split in SPLITS.items()}
    finally:
        dist.destroy_process_group()
    with open(f"{out_dir}/rank{rank}.json", "w") as f:
        json.dump(results, f)


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _spawn(out_dir):
    context = mp.start_processes(
        _worker, args=(_free_port(), str(out_dir)), nprocs=WORLD_SIZE, join=False, start_method="spawn"
    )
    deadline = time.monotonic() + TIMEOUT_S
    try:
        while not context.join(timeout=max(1.0, deadline - time.monotonic())):
            if time.monotonic() > deadline:
                pytest.fail(f"DDP workers did not finish within {TIMEOUT_S} s")
    finally:
        for process in context.processes:
            if process.is_alive():
                process.kill()


@pytest.mark.timeout(TIMEOUT_S + 30)
def test_ddp_equals_one_process(tmp_path, monkeypatch):
    # Spawned children unpickle _worker by this module's dotted name: give them its import root
    # (pytest imported this file without leaving that root on sys.path).
    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[__name__.count(".")]))
    _spawn(tmp_path)
    reference = _results([(0, 7)])
    assert reference["skeleton"]["num_invalid"] == 1
    for rank in range(WORLD_SIZE):
        results = json.loads((tmp_path / f"rank{rank}.json").read_text())
        for case in SPLITS:
            for name, expected in reference.items():
                got = results[case][name]
                assert got.keys() == expected.keys()
                for key, value in expected.items():  # float64 sums: equal up to summation order
                    assert got[key] == pytest.approx(value, rel=1e-12, abs=1e-15), (case, name, key)
