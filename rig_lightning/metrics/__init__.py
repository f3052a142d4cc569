"""Rigging metrics as RigNet defined them (shared/design/METRICS.md).

``functional`` scores one shape; the torchmetrics classes average over a data set and sync under
DDP. Their ``compute()`` returns a dict of floats: log it with ``self.log_dict(metric.compute())``
at epoch end, then ``metric.reset()`` (docs/metrics.md explains why not ``self.log(name, metric)``).
"""

from rig_lightning.metrics import functional
from rig_lightning.metrics.connectivity import ConnectivityMetrics
from rig_lightning.metrics.skeleton import SkeletonMetrics
from rig_lightning.metrics.skinning import SkinningMetrics

__all__ = ["ConnectivityMetrics", "SkeletonMetrics", "SkinningMetrics", "functional"]
