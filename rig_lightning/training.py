"""`RigLightningModule`: the thin Lightning wrapper that trains and validates `RigAnything`.

The network stays a plain `nn.Module` (`self.network`); this module adds the optimizer and its
schedule, loss logging, and validation by real generation scored with the rigging metrics.
Weight averaging (EMA) is Lightning's `EMAWeightAveraging` callback, set in the trainer config:
it swaps the averaged weights in for validation and stores them as the checkpoint's state_dict.
"""

from __future__ import annotations

import io
import math
import warnings
import zlib
from pathlib import Path

import lightning as L
import numpy as np
import torch
from lightning.pytorch.callbacks import Timer
from lightning.pytorch.trainer.states import RunningStage, TrainerFn
from lightning.pytorch.utilities.warnings import PossibleUserWarning
from PIL import Image
from torch import nn
from torchmetrics import MeanMetric

from rig_lightning.metrics import ConnectivityMetrics, SkeletonMetrics, SkinningMetrics, functional
from rig_lightning.model import RigAnything, RigAnythingConfig, Skeleton
from rig_lightning.preemption import SIGNALS
from rig_lightning.viz import figure_to_png, skeleton_figure

# batch key -> RigAnything.forward argument (the pipeline's "skin" is the GT weights the skinning head is scored on)
NETWORK_INPUTS = {
    "points": "points",
    "normals": "normals",
    "joints": "joints",
    "parents": "parents",
    "num_joints": "num_joints",
    "skin": "skin_targets",
}
STAGES = ("val", "test")
LOSS_TERMS = ("joint", "pointer", "connect", "skinning")  # the terms RigAnything.forward returns
# validation scores skinning on the sampled points, `evaluate` on the mesh vertices (docs/metrics.md):
# logged apart (val/skin_points_avg_l1, ...) so the two are never read as one number
POINT_SKIN_NAMES = {name: name.replace("skin_", "skin_points_", 1) for name in SkinningMetrics.score_names}
# Lightning advises sync_dist=True for every epoch-level value under DDP; ours are synced already
warnings.filterwarnings("ignore", ".*when logging on epoch level in distributed setting", PossibleUserWarning)


def unpad(batch: dict, index: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """GT joints [K, 3], parents [K] and feature sizes [K] of shape `index` of a padded batch."""
    k = int(batch["num_joints"][index])
    return batch["joints"][index, :k], batch["parents"][index, :k], batch["feature_size"][index, :k]


def warmup_cosine(step: int, warmup_steps: int, total_steps: float, min_lr_ratio: float) -> float:
    """Learning-rate factor: linear warmup to 1, then cosine decay to `min_lr_ratio`."""
    if step < warmup_steps:
        return (step + 1) / warmup_steps
    if not math.isfinite(total_steps) or total_steps <= warmup_steps:
        return 1.0
    progress = min(1.0, (step - warmup_steps) / (total_steps - warmup_steps))
    return min_lr_ratio + (1 - min_lr_ratio) * 0.5 * (1 + math.cos(math.pi * progress))


def network_inputs(batch: dict) -> dict[str, torch.Tensor]:
    """The keyword arguments of `RigAnything.forward` from a pipeline batch."""
    return {argument: batch[key] for key, argument in NETWORK_INPUTS.items()}


def adamw(
    network: nn.Module, lr: float, weight_decay: float, betas: tuple[float, float], fused: bool = True
) -> torch.optim.AdamW:
    """AdamW with weight decay on the matrices only. `fused`: torch's one-pass kernel where it
    has one (CPU, CUDA) instead of a loop per parameter, for speed (docs/benchmarks.md)."""
    params = [p for p in network.parameters() if p.requires_grad]
    fused = fused and all(p.device.type in ("cpu", "cuda") for p in params)
    return torch.optim.AdamW(
        [
            {"params": [p for p in params if p.ndim >= 2], "weight_decay": weight_decay},
            {"params": [p for p in params if p.ndim < 2], "weight_decay": 0.0},
        ],
        lr=lr,
        betas=betas,
        fused=fused or None,
    )


def schedule_of(trainer: L.Trainer, module: RigLightningModule) -> dict:
    """What ends a fit and shapes its learning rate: the trainer's `max_steps`, `max_epochs` and
    `max_time` (seconds, None: no limit) and the module's `warmup_steps` and `min_lr_ratio`. Every
    checkpoint keeps it (`checkpoint["schedule"]`); `rig-lightning fit --ckpt_path` compares."""
    timer = next((callback for callback in trainer.callbacks if isinstance(callback, Timer)), None)
    remaining = None if timer is None else timer.time_remaining(RunningStage.TRAINING)
    max_time = None if remaining is None else round(remaining + timer.time_elapsed(RunningStage.TRAINING))
    return {
        "max_steps": trainer.max_steps,
        "max_epochs": trainer.max_epochs,
        "max_time": max_time,
        "warmup_steps": module.hparams.warmup_steps,
        "min_lr_ratio": module.hparams.min_lr_ratio,
    }


def batch_seed(keys: list[str]) -> int:
    """A seed that depends only on the shapes of a batch: an evaluation loss draws the same
    diffusion noise in every run and on any number of ranks."""
    return zlib.crc32("\n".join(keys).encode())


def check_loss_weights(weights: dict[str, float]) -> None:
    """Raise ValueError when `weights` names a term the network does not return."""
    unknown = sorted(set(weights) - set(LOSS_TERMS))
    if unknown:
        raise ValueError(f"unknown loss terms {unknown}; the terms are {list(LOSS_TERMS)}")


class RigLightningModule(L.LightningModule):
    """Trains `RigAnything` with the combined loss and validates it by generation.

    Args:
        network: the network's config (see `RigAnythingConfig` and configs/model/).
        lr, weight_decay, betas: AdamW; weight decay applies to matrices only.
        warmup_steps, min_lr_ratio: linear warmup, then cosine decay over the run's steps.
        generation_shapes: shapes per rank and validation epoch that are rigged by real
            generation and scored with the metrics (all shapes get the losses).
        temperature, pointer_temperature, num_samples: generation settings for those shapes
            (the diffusion noise's and the joint pointer's temperatures, None: the same).
        picture_shapes: shapes drawn in the per-epoch picture (0: no picture).
        loss_weights: factors of the loss terms in the objective, by name (joint, pointer,
            connect, skinning); a term not named keeps 1, the paper's plain sum.
    """

    def __init__(
        self,
        network: RigAnythingConfig,
        lr: float = 3e-4,
        weight_decay: float = 0.05,
        betas: tuple[float, float] = (0.9, 0.95),
        warmup_steps: int = 100,
        min_lr_ratio: float = 0.1,
        generation_shapes: int = 16,
        temperature: float = 1.0,
        pointer_temperature: float | None = None,
        num_samples: int = 1,
        picture_shapes: int = 3,
        loss_weights: dict[str, float] | None = None,
    ) -> None:
        super().__init__()
        self.save_hyperparameters()
        check_loss_weights(loss_weights or {})
        self.network = RigAnything(network)
        # Every rank computes every metric at every epoch end, synced over the ranks: sum states
        # that a rank without a batch syncs too, so the collectives match on every rank.
        self.metrics = nn.ModuleDict()
        self.loss_means = nn.ModuleDict()
        for stage in STAGES:
            self.metrics[f"{stage}_skeleton"] = SkeletonMetrics()
            self.metrics[f"{stage}_connectivity"] = ConnectivityMetrics()
            self.metrics[f"{stage}_skinning"] = SkinningMetrics()
            # CD-J2J of as many random surface points as GT joints: the "learned nothing" level
            self.metrics[f"{stage}_random_cd_j2j"] = MeanMetric()
            # |generated joints - GT joints| per shape: does it stop at the right length?
            self.metrics[f"{stage}_joint_count_error"] = MeanMetric()
            for name in ("loss", *LOSS_TERMS):  # under teacher forcing, weighted by batch size
                self.loss_means[f"{stage}_{name}"] = MeanMetric()
        self._generated_shapes = 0
        self._picture: tuple | None = None
        self._pending_rng_states: dict | None = None  # from a checkpoint, put back at epoch start

    # -- training ---------------------------------------------------------------------------

    def _losses(self, batch: dict) -> dict[str, torch.Tensor]:
        """The network's loss terms and, as ``loss``, their sum weighted by `loss_weights`."""
        losses = self.network(**network_inputs(batch))
        weights = self.hparams.loss_weights or {}
        losses["loss"] = sum(weights.get(k, 1.0) * v for k, v in losses.items() if k != "loss")
        return losses

    def _loss_names(self) -> list[str]:
        """The terms the network returns (the pointer's only with a joint pointer), and `loss`."""
        return [
            "loss",
            *(term for term in LOSS_TERMS if term != "pointer" or self.network.pointer is not None),
        ]

    def training_step(self, batch: dict, batch_idx: int) -> torch.Tensor:
        losses = self._losses(batch)
        size = len(batch["points"])
        self.log_dict({f"train/{k}": v for k, v in losses.items() if k != "loss"}, batch_size=size)
        self.log("train/loss", losses["loss"], prog_bar=True, batch_size=size)
        return losses["loss"]

    def configure_optimizers(self):
        # Lightning refuses to clip the gradients of a fused optimizer under mixed precision (it
        # takes such an optimizer to unscale them itself), so mixed precision keeps the loop
        mixed = str(self.trainer.precision).endswith("-mixed")
        optimizer = adamw(
            self.network, self.hparams.lr, self.hparams.weight_decay, self.hparams.betas, fused=not mixed
        )
        total = self.trainer.estimated_stepping_batches  # a resume may not change it unasked (cli.py)
        schedule = torch.optim.lr_scheduler.LambdaLR(
            optimizer,
            lambda step: warmup_cosine(step, self.hparams.warmup_steps, total, self.hparams.min_lr_ratio),
        )
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": schedule, "interval": "step"}}

    # -- checkpoints ------------------------------------------------------------------------
    # Lightning restores weights, optimizer, schedule, step and callbacks (EMA) but not the random
    # generator that draws every step's diffusion timesteps and noise. It is saved here and put
    # back when the next training epoch starts: at that point the uninterrupted run has made the
    # same draws since the save (Lightning, resuming, first re-enters the finished epoch and draws
    # a DataLoader seed for it). So a run resumed at an epoch boundary takes exactly the steps the
    # uninterrupted run takes. Under DDP rank 0 writes the checkpoint; every rank is seeded alike.

    def _rng_states(self) -> dict:
        if self._pending_rng_states is not None:  # saved again before it was put back
            return self._pending_rng_states
        states = {"torch": torch.get_rng_state()}
        if torch.cuda.is_available():
            states["torch.cuda"] = torch.cuda.get_rng_state_all()
        return states

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        checkpoint["rng_states"] = self._rng_states()
        checkpoint["schedule"] = schedule_of(self.trainer, self)

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        # only when resuming a fit: loading weights for inference must not reseed the caller
        if self._trainer is not None and self._trainer.state.fn == TrainerFn.FITTING:
            self._pending_rng_states = checkpoint.get("rng_states")

    def on_train_epoch_start(self) -> None:
        states, self._pending_rng_states = self._pending_rng_states, None
        if states is None:
            return
        torch.set_rng_state(states["torch"])
        if "torch.cuda" in states and torch.cuda.is_available():
            torch.cuda.set_rng_state_all(states["torch.cuda"])

    # -- validation and test ----------------------------------------------------------------

    def on_validation_epoch_start(self) -> None:
        self._generated_shapes = 0
        self._picture = None

    on_test_epoch_start = on_validation_epoch_start

    def validation_step(self, batch: dict, batch_idx: int) -> None:
        self._evaluate(batch, "val")

    def test_step(self, batch: dict, batch_idx: int) -> None:
        self._evaluate(batch, "test")

    def _evaluate(self, batch: dict, stage: str) -> None:
        size = len(batch["points"])
        if size == 0:  # what a rank that ran out of batches gets while others have some
            return
        cuda = [self.device.index or 0] if self.device.type == "cuda" else []
        with torch.random.fork_rng(devices=cuda):  # training's random stream is left as it was
            torch.manual_seed(batch_seed(batch["__key__"]))
            losses = self._losses(batch)
        for name in self._loss_names():
            self.loss_means[f"{stage}_{name}"].update(losses[name].detach(), size)
        count = min(size, self.hparams.generation_shapes - self._generated_shapes)
        if count > 0:
            self._score_generation({k: v[:count] for k, v in batch.items()}, stage)
            self._generated_shapes += count

    def _generation_settings(self) -> dict:
        return {key: self.hparams[key] for key in ("temperature", "pointer_temperature", "num_samples")}

    @torch.no_grad()
    def _score_generation(self, batch: dict, stage: str) -> None:
        points, normals = batch["points"], batch["normals"]
        generator = torch.Generator(device=points.device).manual_seed(0)
        predicted = self.network.generate(
            points,
            normals,
            max_joints=self.network.config.max_joints,
            generator=generator,
            **self._generation_settings(),
        )
        gt = [unpad(batch, i) for i in range(len(points))]
        gt_joints, gt_parents, tolerance = zip(*gt)
        self.metrics[f"{stage}_skeleton"].update(
            [s.joints for s in predicted], [s.parents for s in predicted], gt_joints, gt_parents, tolerance
        )
        parents = self.network.predict_parents(points, normals, list(gt_joints))
        self.metrics[f"{stage}_connectivity"].update(parents, gt_joints, gt_parents)
        gt_skeletons = [Skeleton(joints=j, parents=p) for j, p in zip(gt_joints, gt_parents)]
        weights = self.network.skin_weights(points, normals, gt_skeletons)
        gt_weights = [batch["skin"][i, :, : len(j)] for i, j in enumerate(gt_joints)]
        self.metrics[f"{stage}_skinning"].update(weights, gt_weights)
        for skeleton, joints in zip(predicted, gt_joints):
            self.metrics[f"{stage}_joint_count_error"].update(abs(len(skeleton.joints) - len(joints)))
        rng = np.random.default_rng(0)
        for cloud, joints in zip(points.cpu().numpy(), gt_joints):
            chosen = functional.random_surface_joints(cloud, len(joints), rng)
            self.metrics[f"{stage}_random_cd_j2j"].update(functional.cd_j2j(chosen, joints.cpu().numpy()))
        if self._picture is None:
            shown = slice(0, self.hparams.picture_shapes)
            self._picture = (points[shown].cpu().numpy(), predicted[shown], gt[shown])

    def on_validation_epoch_end(self) -> None:
        self._log_metrics("val")
        self._log_picture("val")

    def on_test_epoch_end(self) -> None:
        self._log_metrics("test")

    def _log_metrics(self, stage: str) -> None:
        """Compute (synced over the ranks), log and reset the stage's metrics; every rank makes
        the same calls in the same order, whatever it saw."""
        losses = {name: self.loss_means[f"{stage}_{name}"] for name in self._loss_names()}
        scores = {
            name: self.metrics[f"{stage}_{name}"]
            for name in ("skeleton", "connectivity", "skinning", "random_cd_j2j", "joint_count_error")
        }
        if not SIGNALS.pending:  # else a signal ended the pass on every rank: partial, not logged
            values = {name: float(mean.compute()) for name, mean in losses.items()}
            for name, metric in scores.items():
                computed = metric.compute()
                if isinstance(computed, dict):  # every class reports num_shapes; the skeleton's is kept
                    values.update(
                        {
                            POINT_SKIN_NAMES.get(k, k): v
                            for k, v in computed.items()
                            if name == "skeleton" or k != "num_shapes"
                        }
                    )
                else:
                    values[name] = float(computed)
            self.log_dict({f"{stage}/{k}": float(v) for k, v in values.items()}, sync_dist=False)
        for metric in [*losses.values(), *scores.values()]:
            metric.reset()

    def _log_picture(self, stage: str) -> None:
        if not self.hparams.picture_shapes or SIGNALS.pending:
            return
        wandb_loggers = [logger for logger in self.loggers if hasattr(logger, "log_image")]
        # trainer.log_dir is a broadcast under DDP: every rank asks, or rank 0 waits forever
        folder = None if wandb_loggers else Path(self.trainer.log_dir or ".") / "images"
        if self._picture is None or not self.trainer.is_global_zero:
            return
        points, predicted, gt = self._picture
        fig = skeleton_figure(
            list(points),
            [
                {
                    "predicted": (p.joints.cpu().numpy(), p.parents.cpu().numpy()),
                    "ground truth": (j.cpu().numpy(), q.cpu().numpy()),
                }
                for p, (j, q, _) in zip(predicted, gt)
            ],
        )
        png = figure_to_png(fig)
        for logger in wandb_loggers:
            logger.log_image(f"{stage}/skeletons", [Image.open(io.BytesIO(png))], step=self.global_step)
        if folder is not None:
            folder.mkdir(parents=True, exist_ok=True)
            (folder / f"{stage}_epoch{self.current_epoch:03d}_step{self.global_step}.png").write_bytes(png)

    # -- prediction -------------------------------------------------------------------------

    def predict_step(self, batch: dict, batch_idx: int) -> list[dict]:
        """Rig every shape of a batch of `RigDataModule.predict_dataloader` (which carries the
        meshes): the skeleton generated with the validation settings (the generator seeded by the
        batch's keys) and each mesh vertex's 4 largest skin weights; what `callbacks.RigWriter`
        writes."""
        from rig_lightning.inference import skin_vertices, vertex_normals

        points, normals = batch["points"], batch["normals"]
        generator = torch.Generator(device=points.device).manual_seed(batch_seed(batch["__key__"]))
        skeletons = self.network.generate(
            points,
            normals,
            max_joints=self.network.config.max_joints,
            generator=generator,
            **self._generation_settings(),
        )
        rigs = []
        for i, (key, skeleton) in enumerate(zip(batch["__key__"], skeletons)):
            vertices, faces = batch["mesh_vertices"][i].cpu().numpy(), batch["mesh_faces"][i].cpu().numpy()
            normal = vertex_normals(vertices, faces)
            weights = skin_vertices(
                self.network,
                points[i],
                normals[i],
                skeleton,
                torch.from_numpy(vertices).to(points),
                torch.from_numpy(normal).to(points),
            )
            rigs.append(
                {
                    "key": key,
                    "joints": skeleton.joints.cpu().numpy(),
                    "parents": skeleton.parents.cpu().numpy(),
                    "score": skeleton.score,
                    "vertices": vertices,
                    "faces": faces,
                    "vertex_normals": normal,
                    "weights": weights,
                }
            )
        return rigs
