"""The RigAnything network (torch only): config and presets, model, generated skeletons."""

from .config import PRESETS, RigAnythingConfig
from .generation import Skeleton
from .rig_anything import RigAnything

__all__ = ["PRESETS", "RigAnything", "RigAnythingConfig", "Skeleton"]
