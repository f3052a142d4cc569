"""Assets made of several files that no single-file reader takes (MakeHuman's MPFB2 rigs), written
as RigNet pairs (`<name>.obj` + `<name>_rig.txt`) so that `convert` reads them like any other.

The pair is exact: the OBJ keeps the vertex order, and `write_rig_info` prints float32 values
with 9 significant digits, which read back to the same floats.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from data_tools.convert import Candidate
from rig_lightning.io.mesh import RigFileError, RiggedMesh
from rig_lightning.io.mpfb import read_mpfb
from rig_lightning.io.rignet import write_rig_info

READERS = {"mpfb": read_mpfb}


def derived_candidate(
    reader: str, path: Path, relative: str, folder: Path, tolerance: float
) -> tuple[Candidate, list[str]]:
    """A RigNet-pair candidate for the asset of `path` read by READERS[reader], written under
    `folder`, and the reader's notes (which reading the pair does not repeat); when the asset
    cannot be read, a candidate with the reader's error as its problem."""
    try:
        mesh = READERS[reader](path, renormalize_tolerance=tolerance)
    except RigFileError as error:
        return Candidate(path, relative, problem=str(error) if error.path != str(path) else error.reason), []
    obj = folder / (relative.replace("/", "__") + ".obj")
    write_rignet_pair(mesh, obj)
    return Candidate(obj, relative, rig_path=obj.with_name(f"{obj.stem}_rig.txt")), mesh.notes


def write_rignet_pair(mesh: RiggedMesh, obj: Path) -> None:
    """`obj` (vertices in order, triangles) and `<stem>_rig.txt` beside it."""
    obj.parent.mkdir(parents=True, exist_ok=True)
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in np.asarray(mesh.vertices, np.float32).tolist()]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in mesh.faces.tolist()]
    obj.write_text("\n".join(lines) + "\n")
    write_rig_info(obj.with_name(f"{obj.stem}_rig.txt"), mesh.rig)
