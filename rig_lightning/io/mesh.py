"""Meshes from files, the error every reader in `rig_lightning.io` raises, and the weight-sum rule.

- `RigFileError`: a file that cannot be turned into a rigged mesh; its message names the file and,
  where it helps, the line (`rig_info/12.txt:57: skin line names unknown joint 'arm_l'`).
- `RiggedMesh`: what the readers return (vertices, faces, rig, and notes on what was changed).
- `read_obj`: the vertices of an OBJ in the order of its `v` lines (rig files index them).
- `load_mesh`: any mesh file trimesh reads (.obj through `read_obj`), as float32/int32 arrays.
- `check_mesh`: non-empty, finite, faces in range.
- `settle_weight_sums`: the one rule for skin weights whose rows do not sum to 1 (see below).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rig_lightning.rig import WEIGHT_SUM_TOLERANCE, Rig

# Rows of skin weights summing to 1 within this are renormalised (and a note says so); rows
# further off are an error. 0.01 is also the tolerance of the skinning metrics (docs/metrics.md), and
# covers the rounding of weights printed with few digits or quantised to bytes.
RENORMALIZE_TOLERANCE = 0.01


class RigFileError(ValueError):
    """A file that cannot be read as a (rigged) mesh. `str()` is `path:line: reason`."""

    def __init__(self, path: str | Path, line: int | None, reason: str):
        self.path, self.line, self.reason = str(path), line, reason
        where = self.path if line is None else f"{self.path}:{line}"
        super().__init__(f"{where}: {reason}")

    def __reduce__(self):  # keep it picklable (multiprocessing) despite the 3-argument init
        return type(self), (self.path, self.line, self.reason)


@dataclass
class RiggedMesh:
    """A mesh with its rig, as read from a file. `notes` lists what the reader changed
    (renormalised weights, pruned bones, ...), so that nothing is fixed silently."""

    vertices: np.ndarray  # (V, 3) float32
    faces: np.ndarray  # (F, 3) int32
    rig: Rig  # weights (V, K)
    notes: list[str] = field(default_factory=list)


def read_obj(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and triangles of a Wavefront OBJ, vertices in the order of the file's `v` lines.

    trimesh (even with `process=False`) re-orders, splits or drops vertices at texture seams and
    drops unreferenced ones, which breaks files whose vertex ids index the `v` lines (RigNet's
    rig_info, our `_rig.txt`). So `v` and `f` are read here; polygons are fanned into triangles;
    everything else (normals, uvs, groups, materials) is ignored.
    """
    try:
        text = Path(path).read_text(errors="replace")
    except OSError as error:
        raise RigFileError(path, None, f"cannot read the file ({error.strerror})") from None
    parsed = _parse_triangle_obj(text)
    vertices, faces = parsed if parsed is not None else _parse_obj_lines(text, path)
    check_mesh(vertices, faces, path)
    return vertices, faces.astype(np.int32)


# `v x y z ...` and `f a b c` lines (ids positive, each maybe followed by /uv/normal ids), in an
# ASCII text whose only whitespace within lines is spaces, tabs and the \r of \r\n
_V_LINE = re.compile(r"^[ \t]*v[ \t]+(\S+)[ \t]+(\S+)[ \t]+(\S+)", re.M)
_TRIANGLE_LINE = re.compile(r"^[ \t]*f" + r"[ \t]+(\d+)(?:/\S*)?" * 3 + r"[ \t\r]*$", re.M)
_ANY_V_LINE, _ANY_F_LINE = re.compile(r"^[ \t]*v\s", re.M), re.compile(r"^[ \t]*f\s", re.M)


def _parse_triangle_obj(text: str) -> tuple[np.ndarray, np.ndarray] | None:
    """The common OBJ (triangles, positive ids, ASCII) read with regular expressions, a few
    times faster than line by line; None for any other file, which `_parse_obj_lines` reads
    (and whose errors it places on their line)."""
    if (
        not text.isascii()
        or any(c in text for c in "\x0b\x0c\x1c\x1d\x1e\x1f")
        or (text.count("\r") != text.count("\r\n"))
    ):
        return None  # whitespace or line breaks that str.split and splitlines see and [ \t] does not
    vertex_rows, face_rows = _V_LINE.findall(text), _TRIANGLE_LINE.findall(text)
    if len(vertex_rows) != len(_ANY_V_LINE.findall(text)) or len(face_rows) != len(_ANY_F_LINE.findall(text)):
        return None  # a short vertex line, a polygon, a negative id or a malformed face
    try:
        vertices = np.array(vertex_rows, np.float32).reshape(-1, 3)
    except ValueError:
        return None  # a malformed number
    faces = np.array(face_rows, np.int64).reshape(-1, 3) - 1
    return (vertices, faces) if not faces.size or faces.min() >= 0 else None  # id 0: an error


def _parse_obj_lines(text: str, path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (float32) and fanned triangles (int64) of an OBJ's text, line by line; raises
    RigFileError naming the line of a malformed `v` or `f` line."""
    vertices: list[list[float]] = []
    faces: list[list[int]] = []
    for number, line in enumerate(text.splitlines(), 1):
        tokens = line.split()
        if not tokens:
            continue
        if tokens[0] == "v":
            try:
                vertices.append([float(t) for t in tokens[1:4]])
            except ValueError:
                raise RigFileError(path, number, f"malformed vertex line {line.strip()!r}") from None
            if len(vertices[-1]) != 3:
                raise RigFileError(path, number, "vertex line has fewer than 3 coordinates")
        elif tokens[0] == "f":
            try:
                # 1-based ids; negative ids count back from the latest vertex
                raw = [int(t.split("/")[0]) for t in tokens[1:]]
            except ValueError:
                raise RigFileError(path, number, f"malformed face line {line.strip()!r}") from None
            if len(raw) < 3:
                raise RigFileError(path, number, "face line has fewer than 3 vertices")
            ids = [i - 1 if i > 0 else len(vertices) + i for i in raw]
            if 0 in raw or min(ids) < 0:
                raise RigFileError(path, number, "face line has vertex id 0 or one before the first vertex")
            faces.extend([ids[0], ids[k], ids[k + 1]] for k in range(1, len(ids) - 1))
    return np.asarray(vertices, np.float32).reshape(-1, 3), np.asarray(faces, np.int64).reshape(-1, 3)


def load_mesh(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (float32) and triangles (int32) of any mesh file trimesh reads (.obj .ply .stl
    .off .glb .gltf ...). A scene is flattened into one mesh with its node transforms applied.
    OBJ files keep the order of their `v` lines (see `read_obj`). Raises RigFileError."""
    path = Path(path)
    if path.suffix.lower() == ".obj":
        return read_obj(path)
    import trimesh

    if not path.is_file():
        raise RigFileError(path, None, "no such file")
    try:
        scene = trimesh.load_scene(str(path), process=False)
        mesh = scene.to_mesh()  # what trimesh.load(force="mesh") does, keeping the scene to look at
    except Exception as error:  # trimesh raises many types for unreadable files
        raise RigFileError(path, None, f"not a readable mesh ({type(error).__name__}: {error})") from None
    vertices = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), np.float32).reshape(-1, 3)
    faces = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))), np.int64).reshape(-1, 3)
    if len(faces) == 0 and any(isinstance(g, trimesh.PointCloud) for g in scene.geometry.values()):
        raise RigFileError(path, None, "a point cloud without faces; a surface mesh is needed")
    check_mesh(vertices, faces, path)
    return vertices, faces.astype(np.int32)


def check_mesh(vertices: np.ndarray, faces: np.ndarray, path: str | Path) -> None:
    """Raise RigFileError unless the mesh has vertices and triangles, finite coordinates, and
    faces that index existing vertices."""
    if len(vertices) == 0:
        raise RigFileError(path, None, "the mesh has no vertices")
    if len(faces) == 0:
        raise RigFileError(path, None, "the mesh has no faces")
    finite = np.isfinite(vertices).all(1)
    if not finite.all():
        vertex = int(np.flatnonzero(~finite)[0])
        raise RigFileError(path, None, f"vertex {vertex} has a non-finite coordinate (NaN or infinity)")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise RigFileError(
            path, None, f"a face uses vertex {int(faces.max())}, but the mesh has {len(vertices)}"
        )


def settle_weight_sums(
    weights: np.ndarray,
    path: str | Path,
    tolerance: float,
    notes: list[str],
    lines: np.ndarray | None = None,
) -> np.ndarray:
    """Apply the weight-sum rule to dense skin weights (V, K) and return them (float32).

    Rows summing to 1 within `rig.WEIGHT_SUM_TOLERANCE` are rescaled to exactly 1 (float noise, no
    note); rows within `tolerance` (e.g. RENORMALIZE_TOLERANCE) are renormalised and counted in a
    note; any other row raises RigFileError naming the first such vertex (and its line, when
    `lines[v]` gives the line each row came from). Pass tolerance 0 to be strict.
    """
    weights = np.asarray(weights, np.float64)
    sums = weights.sum(1)
    error = np.abs(sums - 1)
    bad = np.flatnonzero(~(error <= max(tolerance, WEIGHT_SUM_TOLERANCE)))  # NaN counts as bad
    if len(bad):
        vertex = int(bad[0])
        line = None if lines is None else int(lines[vertex])
        raise RigFileError(
            path,
            line,
            f"skin weights of vertex {vertex} sum to {sums[vertex]:.4f}, not 1 "
            f"(tolerance {max(tolerance, WEIGHT_SUM_TOLERANCE):g}; {len(bad)} of {len(sums)} vertices are off)",
        )
    renormalised = int((error > WEIGHT_SUM_TOLERANCE).sum())
    if renormalised:
        notes.append(
            f"renormalised the skin weights of {renormalised} of {len(sums)} vertices "
            f"(sums off by up to {error.max():.4f})"
        )
    return (weights / sums[:, None]).astype(np.float32)
