"""A real-asset set anyone can rebuild: rigged assets found in registry packages (Debian, PyPI),
converted and written as shards split by package (`rig-data packages`)."""

from .build import run_packages
from .catalogue import PACKAGES, package_named

__all__ = ["PACKAGES", "package_named", "run_packages"]
