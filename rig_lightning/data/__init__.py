"""The data layer: WebDataset shard streams and `RigDataModule` (docs/data_pipeline.md)."""

from rig_lightning.data.examples import Example, ExampleConfig, TooManyJoints, collate, make_example
from rig_lightning.data.sampling import sample_surface
from rig_lightning.data.sources import resolve_datasets, resolve_urls
from rig_lightning.data.streams import DataError, EvalStream, TrainStream

_LIGHTNING_NAMES = {"EpochLoader", "RigDataModule", "SkipReport"}


def __getattr__(name: str):
    # Imported on first use: a DataLoader worker started with spawn/forkserver unpickles a stream
    # from this package, and importing Lightning there would cost seconds per worker per epoch.
    if name in _LIGHTNING_NAMES:
        from rig_lightning.data import datamodule

        return getattr(datamodule, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "DataError",
    "EpochLoader",
    "EvalStream",
    "Example",
    "ExampleConfig",
    "RigDataModule",
    "SkipReport",
    "TooManyJoints",
    "TrainStream",
    "collate",
    "make_example",
    "resolve_datasets",
    "resolve_urls",
    "sample_surface",
]
