"""From a file's bones and per-vertex skin to a valid `Rig`: the steps every binary game-format
reader shares (0 A.D. PMD, SuperTuxKart SPM, ...).

- `BinaryReader`: little-endian fields in order; reading past the end names the file.
- `drop_unskinned`: vertices with no skin weight at all (a kart body, a prop that the engine
  moves as a whole) are left out with the faces that use them, and a note says how many.
- `skinned_rig`: helper bones (no weight on themselves nor on any descendant) are pruned, with a
  note naming them; several roots that each carry weight are an error ("several roots"); the
  rest is checked by `Rig.validate`. Every problem is a `RigFileError` naming the file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rig_lightning.io.mesh import RigFileError, check_mesh
from rig_lightning.rig import Rig, RigError


class BinaryReader:
    """Little-endian fields of a file's bytes, in order; running past the end is a RigFileError."""

    def __init__(self, path: str | Path, data: bytes):
        self.path, self.data, self.offset = path, data, 0

    def take(self, fmt, count: int = 1) -> np.ndarray:
        """`count` values of numpy dtype `fmt` (e.g. "<u4" or a structured dtype)."""
        dtype = np.dtype(fmt)
        end = self.offset + dtype.itemsize * count
        if end > len(self.data):
            reason = f"truncated: needs {end} bytes, the file has {len(self.data)}"
            raise RigFileError(self.path, None, reason)
        values = np.frombuffer(self.data, dtype, count, self.offset)
        self.offset = end
        return values

    def one(self, fmt: str) -> int:
        """One integer field."""
        return int(self.take(fmt)[0])

    def text(self) -> str:
        """A string after its u8 length."""
        return bytes(self.take("u1", self.one("u1"))).decode("utf-8", "replace")


def drop_unskinned(
    path: str | Path, vertices: np.ndarray, faces: np.ndarray, weights: np.ndarray, notes: list[str]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The mesh without the vertices whose weight row is all zero (and the faces using them)."""
    skinned = weights.sum(1) > 0
    if skinned.all():
        return vertices, faces, weights
    if not skinned.any():
        raise RigFileError(path, None, "no vertex carries skin weight (not a rigged asset)")
    new_index = np.cumsum(skinned) - 1
    kept_faces = skinned[faces].all(1)
    notes.append(
        f"left out {int((~skinned).sum())} of {len(skinned)} vertices without skin weight "
        f"and the {int((~kept_faces).sum())} faces that use them"
    )
    vertices, faces = vertices[skinned], new_index[faces[kept_faces]].astype(np.int32)
    check_mesh(vertices, faces, path)
    return vertices, faces, weights[skinned]


def skinned_rig(
    path: str | Path,
    joints: np.ndarray,
    parents: np.ndarray,
    names: list[str],
    weights: np.ndarray,
    notes: list[str],
) -> Rig:
    """The rig of the joints that carry skin weight or lie above one that does (weights (V, K)
    already settled to sum to 1); RigFileError for several weighted roots or a broken tree."""
    parents = np.asarray(parents, np.int64)
    keep = np.zeros(len(parents), bool)
    for joint in np.flatnonzero(weights.sum(0) > 0):
        while joint >= 0 and not keep[joint]:  # an already kept joint has its ancestors kept
            keep[joint] = True
            joint = int(parents[joint])
    kept = np.flatnonzero(keep)
    if len(kept) < len(parents):
        pruned = [names[k] for k in np.flatnonzero(~keep)]
        more = ", ..." if len(pruned) > 8 else ""
        notes.append(f"pruned {len(pruned)} helper bones without skin weight: {', '.join(pruned[:8])}{more}")
    new_index = np.full(len(parents), -1)
    new_index[kept] = np.arange(len(kept))
    kept_parents = np.where(parents[kept] < 0, -1, new_index[np.maximum(parents[kept], 0)])
    kept_names = [names[k] for k in kept]
    roots = np.flatnonzero(kept_parents < 0)
    if len(roots) > 1:
        listed = ", ".join(repr(kept_names[k]) for k in roots[:8]) + (", ..." if len(roots) > 8 else "")
        raise RigFileError(path, None, f"several roots: {listed} each carry skin weight")
    rig = Rig(np.asarray(joints)[kept], kept_parents, kept_names, weights[:, kept])
    try:
        return rig.validate(len(weights))
    except RigError as error:
        raise RigFileError(path, None, str(error)) from None
