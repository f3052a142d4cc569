"""RigDataModule under a real Lightning Trainer, and with spawned workers."""

import os

import lightning as L
import torch
from torch.utils.data import DataLoader

from rig_lightning.data import RigDataModule, SkipReport
from rig_lightning.data.examples import SPATIAL_AXIS
from rig_lightning.io.shards import DatasetWriter

from .data_assets import fake_trainer, make_asset, shard_of_keys, tree_skeleton


class KeyRecorder(L.LightningModule):
    """Trains one scalar on the batches and records what it was given, per epoch."""

    def __init__(self):
        super().__init__()
        self.weight = torch.nn.Parameter(torch.zeros(()))
        self.train_keys: dict[int, list[str]] = {}
        self.val_keys: list[str] = []

    def training_step(self, batch, batch_index):
        assert "__skipped__" not in batch  # taken out by RigDataModule.on_before_batch_transfer
        self.train_keys.setdefault(self.current_epoch, []).extend(batch["__key__"])
        return (self.weight * batch["points"].mean() - 1) ** 2

    def validation_step(self, batch, batch_index):
        self.val_keys.extend(batch["__key__"])

    def configure_optimizers(self):
        return torch.optim.SGD(self.parameters(), lr=0.1)


def test_fit_streams_new_samples_each_epoch_and_reports_skips(dataset):
    directory, keys = dataset
    module = RigDataModule(
        train=str(directory),
        val=str(directory),
        num_points=32,
        max_joints=8,
        batch_size=2,
        num_workers=1,
        batches_per_epoch=3,
        shuffle_buffer=4,
    )
    model = KeyRecorder()
    trainer = L.Trainer(
        accelerator="cpu",
        devices=1,
        max_epochs=2,
        num_sanity_val_steps=0,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        callbacks=[SkipReport()],
    )
    trainer.fit(model, datamodule=module)
    assert [len(model.train_keys[epoch]) for epoch in (0, 1)] == [6, 6]
    assert model.train_keys[0] != model.train_keys[1]
    assert sorted(model.val_keys) == sorted(keys["val"] * 2)  # two validation epochs
    assert trainer.callback_metrics["data/train_corrupt_samples"] == 0
    assert trainer.callback_metrics["data/val_bad_shards"] == 0
    assert "RANK" not in os.environ and "WORLD_SIZE" not in os.environ  # restored by teardown


def test_no_validation_data_means_no_validation_loader(dataset):
    directory, _ = dataset
    assert RigDataModule(train=str(directory)).val_dataloader() == []


def test_spawned_workers_split_by_the_rank_setup_published(dataset):
    directory, _ = dataset
    module = RigDataModule(val=str(directory), num_points=16, max_joints=8, batch_size=2)
    module.trainer = fake_trainer(rank=1, world_size=2)
    module.setup("validate")
    # A spawned worker has no process group; only the environment tells it its rank.
    loader = DataLoader(
        module.val_dataloader().dataset, batch_size=None, num_workers=2, multiprocessing_context="spawn"
    )
    keys = [key for batch in loader for key in batch["__key__"]]
    module.teardown("validate")
    owner = shard_of_keys(directory, "val")
    assert sorted(keys) == sorted(
        key for key, shard in owner.items() if shard in ("val-000001.tar", "val-000003.tar")
    )


def test_a_spatial_sibling_order_holds_for_training_and_evaluation(tmp_path):
    with DatasetWriter(tmp_path, shard_size=2) as writer:  # branching skeletons
        for index in range(8):
            asset = make_asset(f"tree_{index}", *tree_skeleton(), bend=0.05 * index)
            writer.write(asset, "train" if index < 4 else "val")
    kwargs = dict(
        train=str(tmp_path),
        val=str(tmp_path),
        num_points=16,
        max_joints=8,
        batch_size=2,
        num_workers=0,
        batches_per_epoch=2,
    )
    spatial = RigDataModule(**kwargs, sibling_order="spatial")
    stored = RigDataModule(**kwargs)  # random for training, index order for evaluation
    for module in (spatial, stored):
        module.trainer = fake_trainer()
        module.setup("fit")
    axis = torch.tensor(SPATIAL_AXIS, dtype=torch.float32)
    for batch in [*spatial.train_dataloader(), *spatial.val_dataloader()]:
        for joints, parents in zip(batch["joints"], batch["parents"]):
            for parent in range(8):
                children = torch.nonzero(parents == parent)[:, 0]
                assert (children.diff() == 1).all() and (joints[children] @ axis).diff().ge(0).all()
    # evaluation draws the same samples either way: the same joints, the tree's in another order
    for ours, theirs in zip(spatial.val_dataloader(), stored.val_dataloader()):
        assert torch.equal(ours["points"], theirs["points"])
        assert torch.equal(ours["joints"].sort(1).values, theirs["joints"].sort(1).values)
        assert not torch.equal(ours["joints"], theirs["joints"])
