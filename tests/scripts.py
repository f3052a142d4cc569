"""The repository's scripts (benchmarks/, studies/, reports/) are files, not a package:
`script_module` imports one with its folder on the path for that import only, since several
import their siblings (rig_speed.py imports harness.py, results.py its report modules)."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path
from types import ModuleType

REPO = Path(__file__).resolve().parents[1]


def script_module(folder: str, name: str) -> ModuleType:
    """`REPO/folder/name.py` as a module."""
    path = str(REPO / folder)
    sys.path.insert(0, path)
    try:
        return importlib.import_module(name)
    finally:
        sys.path.remove(path)
