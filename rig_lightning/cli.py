"""`rig-lightning fit|validate|test|predict`: LightningCLI over `RigLightningModule` and `RigDataModule`.

YAML files in configs/ are read with OmegaConf (`${...}` interpolation within a file); a group
may name another file (`model: model/small.yaml`). Values that must agree are linked, not
repeated: the data loader pads to the network's `max_joints` and samples its `num_points`.
"""
from __future__ import annotations

from lightning.pytorch.cli import LightningCLI

from rig_lightning.data import RigDataModule
from rig_lightning.training import RigLightningModule


class RigLightningCLI(LightningCLI):
    def add_arguments_to_parser(self, parser) -> None:
        parser.link_arguments("model.network.max_joints", "data.max_joints")
        parser.link_arguments("model.network.num_points", "data.num_points")


def cli_main(args: list[str] | None = None) -> RigLightningCLI:
    """Run LightningCLI with our classes; `args` defaults to the command line."""
    return RigLightningCLI(
        RigLightningModule,
        RigDataModule,
        parser_kwargs={"parser_mode": "omegaconf"},
        # a resumed or requeued run writes its config.yaml into the same folder again
        save_config_kwargs={"overwrite": True},
        seed_everything_default=0,
        args=args,
    )
