"""Rigging metrics as RigNet defined them (docs/metrics.md).

``functional`` scores one shape; the torchmetrics classes average over a data set and sync under
DDP. Their ``compute()`` returns a dict of floats: log it with ``self.log_dict(metric.compute())``
at epoch end, then ``metric.reset()`` (docs/metrics.md explains why not ``self.log(name, metric)``).
"""

from rig_lightning.metrics import functional

_CLASSES = {
    "ConnectivityMetrics": "connectivity",
    "SkeletonMetrics": "skeleton",
    "SkinningMetrics": "skinning",
}


def __getattr__(name: str):
    # Imported on first use: the data tools' worker processes need only `feature_size`, and
    # importing torchmetrics there costs seconds of start-up per worker.
    if name in _CLASSES:
        import importlib

        return getattr(importlib.import_module(f"rig_lightning.metrics.{_CLASSES[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["ConnectivityMetrics", "SkeletonMetrics", "SkinningMetrics", "functional"]
