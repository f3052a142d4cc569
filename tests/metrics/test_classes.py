"""The torchmetrics classes: averages over shapes, invalid shapes, the Lightning convention."""

import math

import lightning as L
import pytest
import torch

from rig_lightning.metrics import ConnectivityMetrics, SkeletonMetrics, SkinningMetrics
from rig_lightning.metrics import functional as F

from .skeletons import T_JOINTS, T_PARENTS, random_shape, random_weights

T_J, T_P = torch.tensor(T_JOINTS, dtype=torch.float32), torch.tensor(T_PARENTS)


def test_skeleton_metrics_average_valid_shapes_and_count_invalid():
    metric = SkeletonMetrics()
    tol = torch.full((4,), 0.05)
    shifted = T_J + torch.tensor([0.0, 0.0, 0.01])
    metric.update([T_J, shifted], [T_P, T_P], [T_J, T_J], [T_P, T_P], [tol, tol])
    metric.update([torch.zeros(0, 3)], [torch.zeros(0, dtype=torch.long)], [T_J], [T_P], [tol])
    result = metric.compute()
    assert all(isinstance(v, float) for v in result.values())
    assert result["num_shapes"] == 3 and result["num_invalid"] == 1
    assert result["iou"] == 1 and result["edit_distance"] == 0
    for key in ("cd_j2j", "cd_j2b", "cd_b2b"):
        assert result[key] == pytest.approx(0.005)  # mean of 0 and 0.01


def test_skeleton_metrics_match_functional_means():
    generator = torch.Generator().manual_seed(1)
    shapes = [random_shape(generator, p, g) for p, g in [(5, 7), (9, 4), (1, 6)]]
    metric = SkeletonMetrics()
    metric.update(*map(list, zip(*shapes)))
    result = metric.compute()
    per_shape = [F.skeleton_scores(*shape) for shape in shapes]
    for key in SkeletonMetrics.score_names:
        assert result[key] == pytest.approx(sum(s[key] for s in per_shape) / 3)


def test_all_invalid_gives_nan_averages():
    metric = SkeletonMetrics()
    metric.update([torch.zeros(0, 3)], [torch.zeros(0)], [T_J], [T_P], [torch.ones(4)])
    result = metric.compute()
    assert math.isnan(result["iou"]) and result["num_invalid"] == 1


def test_connectivity_metrics():
    metric = ConnectivityMetrics()
    metric.update([T_P, torch.tensor([-1, 0, 1, 2])], [T_J, T_J], [T_P, T_P])
    result = metric.compute()
    assert result["num_shapes"] == 2
    assert result["connectivity_accuracy"] == pytest.approx((1 + 2 / 3) / 2)
    assert result["connectivity_edit_distance"] == pytest.approx(1.0)  # 0 and 2
    expected_b2b = F.cd_b2b(T_JOINTS, [-1, 0, 1, 2], T_JOINTS, T_PARENTS) / 2
    assert result["connectivity_cd_b2b"] == pytest.approx(expected_b2b)


def test_skinning_metrics_threshold_and_skipped_shapes():
    generator = torch.Generator().manual_seed(2)
    shapes = [random_weights(generator, 50, 6), random_weights(generator, 30, 4)]
    no_valid_vertex = (torch.full((3, 2), 0.5), torch.full((3, 2), 0.1))
    for threshold in (0.5, 0.2):
        metric = SkinningMetrics(rel_threshold=threshold)
        metric.update(*map(list, zip(*shapes, no_valid_vertex)))
        result = metric.compute()
        assert result["num_shapes"] == 2
        per_shape = [F.skinning_scores(p, g, threshold) for p, g in shapes]
        for key in ("precision", "recall", "avg_l1", "max_l1"):
            assert result[f"skin_{key}"] == pytest.approx(sum(s[key] for s in per_shape) / 2)


def test_batch_lists_must_agree():
    with pytest.raises(ValueError, match="differ in length"):
        ConnectivityMetrics().update([T_P], [T_J, T_J], [T_P])


class _ValidationModule(L.LightningModule):
    """Validation the way docs/metrics.md says: update per step, log_dict(compute()) per epoch."""

    def __init__(self):
        super().__init__()
        self.skeleton = SkeletonMetrics()

    def validation_step(self, batch, batch_idx):
        shift = torch.tensor([0.0, 0.0, 0.01 * batch_idx])
        self.skeleton.update([T_J + shift], [T_P], [T_J], [T_P], [torch.full((4,), 0.05)])

    def on_validation_epoch_end(self):
        self.log_dict({f"val/{k}": v for k, v in self.skeleton.compute().items()})
        self.skeleton.reset()


def test_lightning_logs_the_computed_dict():
    trainer = L.Trainer(
        accelerator="cpu",
        devices=1,
        logger=False,
        enable_progress_bar=False,
        enable_model_summary=False,
        enable_checkpointing=False,
    )
    module = _ValidationModule()
    trainer.validate(module, dataloaders=[torch.zeros(3)], verbose=False)
    logged = trainer.callback_metrics
    assert logged["val/num_shapes"] == 3
    assert logged["val/cd_j2j"] == pytest.approx(0.01)  # mean of 0, 0.01, 0.02
    assert module.skeleton.num_scored == 0  # reset for the next epoch
