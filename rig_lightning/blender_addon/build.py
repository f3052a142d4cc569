"""Write the installable zip of the Blender add-on (docs/blender_addon.md):

    rig-lightning addon --out rig_lightning_addon.zip

The zip holds one folder, `rig_lightning_addon/` (the module name Blender registers): `addon.py`
as its `__init__.py` and `job.py`. Entries carry a fixed date, so the same sources give the same zip.
"""

from __future__ import annotations

import sys
import zipfile
from pathlib import Path

ADDON_MODULE = "rig_lightning_addon"
SOURCES = {"addon.py": "__init__.py", "job.py": "job.py"}  # file here -> name in the add-on folder
ZIP_DATE = (2026, 1, 1, 0, 0, 0)


def build_addon_zip(out: Path) -> Path:
    """Write the add-on zip to `out` (a .zip path; its folder is created) and return `out`."""
    out = Path(out)
    if out.suffix.lower() != ".zip":
        raise ValueError(f"{out}: the add-on file must end in .zip (Blender installs zips)")
    out.parent.mkdir(parents=True, exist_ok=True)
    here = Path(__file__).parent
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as archive:
        for source, name in SOURCES.items():
            entry = zipfile.ZipInfo(f"{ADDON_MODULE}/{name}", ZIP_DATE)
            entry.compress_type = zipfile.ZIP_DEFLATED
            archive.writestr(entry, (here / source).read_bytes())
    return out


def addon(out: Path) -> int:
    """Write the installable zip of the Blender add-on (docs/blender_addon.md) and print its path.

    Args:
        out: the zip file to write, e.g. rig_lightning_addon.zip (its folder is created).

    Returns the exit code: 0 when written, 2 (and one line naming the file) when not.
    """
    try:
        print(build_addon_zip(out))
    except (ValueError, OSError) as error:  # a name that is no zip, a place that cannot be written
        print(f"rig-lightning addon: {error}", file=sys.stderr)
        return 2
    return 0
