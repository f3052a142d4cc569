"""Tests of reports/, whose scripts import their siblings: `report_module` imports one with
reports/ on the path for that import only."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path
from types import ModuleType

REPORTS = Path(__file__).resolve().parents[2] / "reports"


def report_module(name: str) -> ModuleType:
    sys.path.insert(0, str(REPORTS))
    try:
        return importlib.import_module(name)
    finally:
        sys.path.remove(str(REPORTS))
