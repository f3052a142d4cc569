"""`EvalLoader` across real gloo ranks: every rank yields the same number of batches, however
few shards and samples there are, and a signal noted on one rank ends every rank's pass at the
same batch (rig_lightning/data/datamodule.py, rig_lightning/preemption.py).

Started with torch.multiprocessing + init_process_group("gloo"), as tests/metrics/test_distributed.py.
"""

import datetime
import json
import signal
import socket
import time
from pathlib import Path

import pytest
import torch
import torch.distributed as dist
import torch.multiprocessing as mp

from rig_lightning.data import EvalStream, ExampleConfig, resolve_urls
from rig_lightning.data.datamodule import EvalLoader
from rig_lightning.io.shards import encode_sample
from rig_lightning.preemption import SIGNALS

from .data_assets import chain_asset, write_shard

WORLD_SIZE = 3
TIMEOUT_S = 120
CASES = {"uneven": 4, "idle_rank": 2, "signal": 4}  # samples in the case's one shard


class Gloo:
    """What `SignalNotes.agree` uses of a Lightning strategy, over this test's gloo group."""

    root_device = torch.device("cpu")
    world_size = WORLD_SIZE

    def reduce(self, tensor, reduce_op):
        dist.all_reduce(tensor, op=dist.ReduceOp.MAX)
        return tensor


def _pass(shard: str, stop_on_first_batch: bool) -> dict:
    """One pass of an EvalLoader (batches of 1): how many batches, and the real keys."""
    SIGNALS.reset()
    stream = EvalStream("val", [resolve_urls(shard, "val")], ExampleConfig(num_points=16, max_joints=8), 1, 0)
    record = {"batches": 0, "keys": []}
    for batch in EvalLoader(stream, Gloo):
        record["batches"] += 1
        record["keys"] += batch["__key__"]
        if stop_on_first_batch and dist.get_rank() == 1:
            SIGNALS.noted_stop = signal.SIGTERM  # as the handler would
    record["stop"] = SIGNALS.stop
    return record


def _worker(rank, port, folder):
    torch.set_num_threads(1)
    dist.init_process_group(
        "gloo",
        init_method=f"tcp://127.0.0.1:{port}",
        rank=rank,
        world_size=WORLD_SIZE,
        timeout=datetime.timedelta(seconds=60),
    )
    try:
        results = {case: _pass(f"{folder}/{case}.tar", case == "signal") for case in CASES}
    finally:
        dist.destroy_process_group()
    Path(f"{folder}/rank{rank}.json").write_text(json.dumps(results))


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.timeout(TIMEOUT_S + 30)
def test_every_rank_yields_the_same_batches_and_stops_together(tmp_path, monkeypatch):
    keys = {}
    for case, count in CASES.items():
        samples = [encode_sample(chain_asset(index)) for index in range(count)]
        write_shard(tmp_path / f"{case}.tar", samples)
        keys[case] = sorted(sample["__key__"] for sample in samples)
    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[__name__.count(".")]))
    context = mp.start_processes(
        _worker, args=(_free_port(), str(tmp_path)), nprocs=WORLD_SIZE, join=False, start_method="spawn"
    )
    deadline = time.monotonic() + TIMEOUT_S
    try:
        while not context.join(timeout=max(1.0, deadline - time.monotonic())):
            if time.monotonic() > deadline:
                pytest.fail(f"the ranks did not finish within {TIMEOUT_S} s")
    finally:
        for process in context.processes:
            if process.is_alive():
                process.kill()
    ranks = [json.loads((tmp_path / f"rank{rank}.json").read_text()) for rank in range(WORLD_SIZE)]
    # 4 samples on 3 ranks: 2, 1 and 1 real batches, padded to 2 everywhere
    assert [r["uneven"]["batches"] for r in ranks] == [2, 2, 2]
    assert [len(r["uneven"]["keys"]) for r in ranks] == [2, 1, 1]
    assert sorted(key for r in ranks for key in r["uneven"]["keys"]) == keys["uneven"]
    # 2 samples on 3 ranks: rank 2 has none and yields one empty batch
    assert [r["idle_rank"]["batches"] for r in ranks] == [1, 1, 1] and ranks[2]["idle_rank"]["keys"] == []
    assert sorted(key for r in ranks for key in r["idle_rank"]["keys"]) == keys["idle_rank"]
    # rank 1 noted SIGTERM after its first batch: every rank ends after that batch and knows why
    assert [(r["signal"]["batches"], r["signal"]["stop"]) for r in ranks] == [(1, signal.SIGTERM)] * 3
