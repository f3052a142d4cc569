"""RigNet's rig_info text format, read and written.

One record per line, names without whitespace, vertex ids 0-based into the mesh's OBJ `v` lines:

    joints NAME x y z               one per joint (bind-pose position)
    root NAME                       exactly one
    skin VERTEX_ID NAME w NAME w    one per vertex; weights sum to 1
    hier PARENT CHILD               one per non-root joint

Bad input raises `RigFileError` naming the file and line (`rig_info/12.txt:57: skin line names
unknown joint 'arm_l'`): unknown joints, malformed or non-finite numbers, truncated lines or
files, several roots, cycles, weights that do not sum to 1 (see `mesh.settle_weight_sums`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from rig_lightning.io.mesh import RigFileError, RiggedMesh, read_obj, settle_weight_sums
from rig_lightning.rig import Rig, RigError, bfs_order, children_of


def read_rignet(
    obj_path: str | Path, rig_path: str | Path, *, renormalize_tolerance: float = 0.0
) -> RiggedMesh:
    """A RigNet asset: the OBJ mesh (vertex order of its `v` lines) and its rig_info file."""
    vertices, faces = read_obj(obj_path)
    notes: list[str] = []
    rig = read_rig_info(rig_path, len(vertices), renormalize_tolerance=renormalize_tolerance, notes=notes)
    return RiggedMesh(vertices, faces, rig, notes)


def read_rig_info(
    path: str | Path,
    num_vertices: int | None = None,
    *,
    renormalize_tolerance: float = 0.0,
    notes: list[str] | None = None,
) -> Rig:
    """The rig of a rig_info file, with dense weights over `num_vertices` vertices (default: the
    largest vertex id + 1; no skin lines and no `num_vertices` gives a rig without weights).

    Weight rows off 1 by at most `renormalize_tolerance` are renormalised and counted in `notes`
    (if given); the default is strict. Raises RigFileError for any bad input.
    """
    notes = [] if notes is None else notes
    try:
        text = Path(path).read_text(errors="replace")
    except OSError as error:
        raise RigFileError(path, None, f"cannot read the file ({error.strerror})") from None
    records: dict[str, list[tuple[int, list[str]]]] = {kind: [] for kind in _SHAPES}
    for number, line in enumerate(text.splitlines(), 1):
        tokens = line.split()
        if not tokens:
            continue
        if tokens[0] not in records:
            raise RigFileError(
                path, number, f"unknown record {tokens[0]!r} (expected joints, root, skin or hier)"
            )
        fields = len(tokens) - 1
        valid, shape = _SHAPES[tokens[0]]
        if not valid(fields):  # checked in file order, so a truncated last line is named first
            raise RigFileError(
                path, number, f"{tokens[0]} line needs {shape}, has {fields} fields (truncated?)"
            )
        records[tokens[0]].append((number, tokens[1:]))

    names, positions, joint_lines = _read_joints(path, records["joints"])
    index = {name: k for k, name in enumerate(names)}
    root = _read_root(path, records["root"], index)
    parents = _read_hierarchy(path, records["hier"], index, names, root, joint_lines)
    weights = _read_skin(path, records["skin"], index, num_vertices, renormalize_tolerance, notes)
    try:
        return Rig(positions, parents, names, weights).validate(num_vertices)
    except RigError as error:  # the checks above should leave nothing for this; keep the file name
        raise RigFileError(path, None, str(error)) from None


# Field counts of each record: (check, description).
_SHAPES = {
    "joints": (lambda n: n == 4, "a name and 3 coordinates"),
    "root": (lambda n: n == 1, "one joint name"),
    "skin": (lambda n: n >= 3 and n % 2 == 1, "a vertex id and NAME WEIGHT pairs"),
    "hier": (lambda n: n == 2, "a parent and a child name"),
}


def _number(path, line: int, token: str, what: str) -> float:
    try:
        value = float(token)
    except ValueError:
        raise RigFileError(path, line, f"malformed number {token!r} for {what}") from None
    if not math.isfinite(value):
        raise RigFileError(path, line, f"{what} is {token}, not a finite number")
    return value


def _read_joints(path, records) -> tuple[list[str], np.ndarray, list[int]]:
    names: list[str] = []
    positions: list[list[float]] = []
    lines: list[int] = []
    seen: dict[str, int] = {}
    for line, tokens in records:
        name = tokens[0]
        if name in seen:
            raise RigFileError(path, line, f"joint {name!r} is defined twice (first at line {seen[name]})")
        seen[name] = line
        names.append(name)
        positions.append([_number(path, line, t, f"a coordinate of joint {name!r}") for t in tokens[1:]])
        lines.append(line)
    if not names:
        raise RigFileError(path, None, "no joints lines (empty or truncated file?)")
    return names, np.asarray(positions, np.float32), lines


def _joint(path, line: int, index: dict[str, int], name: str, record: str) -> int:
    if name not in index:
        raise RigFileError(path, line, f"{record} line names unknown joint {name!r}")
    return index[name]


def _read_root(path, records, index) -> int:
    if not records:
        raise RigFileError(path, None, "no root line (truncated file?)")
    if len(records) > 1:
        raise RigFileError(path, records[1][0], f"a second root line (the first is at line {records[0][0]})")
    line, tokens = records[0]
    return _joint(path, line, index, tokens[0], "root")


def _read_hierarchy(path, records, index, names, root, joint_lines) -> np.ndarray:
    parents = np.full(len(names), -1, np.int64)
    hier_line = [0] * len(names)
    for line, tokens in records:
        parent = _joint(path, line, index, tokens[0], "hier")
        child = _joint(path, line, index, tokens[1], "hier")
        if child == root:
            raise RigFileError(path, line, f"hier line gives the root {names[root]!r} a parent")
        if parents[child] >= 0:
            raise RigFileError(
                path,
                line,
                f"joint {names[child]!r} gets a second parent (the first at line {hier_line[child]})",
            )
        parents[child], hier_line[child] = parent, line
    for joint in np.flatnonzero(parents < 0):
        if joint != root:
            raise RigFileError(
                path,
                joint_lines[joint],
                f"several roots: joint {names[joint]!r} has no parent (no hier line; "
                f"truncated file?) and is not the root {names[root]!r}",
            )
    reached = np.zeros(len(names), bool)
    reached[bfs_order(parents)] = True
    if not reached.all():
        joint = int(np.flatnonzero(~reached)[0])
        raise RigFileError(
            path,
            hier_line[joint],
            f"cycle: following the parents of joint {names[joint]!r} never reaches the root {names[root]!r}",
        )
    return parents


def _read_skin(path, records, index, num_vertices, tolerance, notes) -> np.ndarray | None:
    if not records and num_vertices is None:
        return None
    rows: list[tuple[int, int, dict[int, float]]] = []
    for line, tokens in records:
        try:
            vertex = int(tokens[0])
        except ValueError:
            raise RigFileError(path, line, f"malformed vertex id {tokens[0]!r}") from None
        if vertex < 0 or (num_vertices is not None and vertex >= num_vertices):
            raise RigFileError(
                path, line, f"skin line names vertex {vertex}, outside the mesh's {num_vertices} vertices"
            )
        row: dict[int, float] = {}
        for name, token in zip(tokens[1::2], tokens[2::2]):
            joint = _joint(path, line, index, name, "skin")
            weight = _number(path, line, token, f"the weight of {name!r}")
            if weight < 0:
                raise RigFileError(path, line, f"the weight of {name!r} is negative ({token})")
            row[joint] = row.get(joint, 0.0) + weight
        rows.append((line, vertex, row))
    count = num_vertices if num_vertices is not None else max(vertex for _, vertex, _ in rows) + 1
    weights = np.zeros((count, len(index)), np.float64)
    lines = np.zeros(count, np.int64)
    for line, vertex, row in rows:
        if lines[vertex]:
            raise RigFileError(
                path, line, f"a second skin line for vertex {vertex} (the first at line {lines[vertex]})"
            )
        lines[vertex] = line
        weights[vertex, list(row)] = list(row.values())
    missing = np.flatnonzero(lines == 0)
    if len(missing):
        raise RigFileError(
            path,
            None,
            f"vertex {missing[0]} has no skin line ({len(missing)} of {count} vertices have none; "
            "truncated file?)",
        )
    return settle_weight_sums(weights, path, tolerance, notes, lines)


def write_rig_info(path: str | Path, rig: Rig) -> None:
    """Write `rig` (validated first) as a rig_info file, vertex ids in the rig's weight-row order.

    Names with whitespace get it replaced by `_` (the format splits on whitespace); a ValueError is
    raised if that makes two names equal. Numbers are written with 9 significant digits, so
    float32 values read back exactly.
    """
    rig.validate()
    names = ["_".join(name.split()) or f"joint_{k}" for k, name in enumerate(rig.names)]
    if len(set(names)) != len(names):
        raise ValueError("joint names are not unique once whitespace is replaced by '_'")
    lines = [f"joints {name} {x:.9g} {y:.9g} {z:.9g}" for name, (x, y, z) in zip(names, rig.joints.tolist())]
    order = bfs_order(rig.parents)
    lines.append(f"root {names[order[0]]}")
    if rig.weights is not None:
        vertices, joints = np.nonzero(rig.weights)  # row by row, joints in order within a row
        values = rig.weights[vertices, joints].tolist()
        pairs = [f"{names[k]} {w:.9g}" for k, w in zip(joints.tolist(), values)]
        ends = np.cumsum(np.bincount(vertices, minlength=len(rig.weights))).tolist()
        lines += [
            f"skin {vertex} {' '.join(pairs[start:end])}"
            for vertex, (start, end) in enumerate(zip([0, *ends], ends))
        ]
    children = children_of(rig.parents)
    lines += [f"hier {names[parent]} {names[child]}" for parent in order for child in children[parent]]
    Path(path).write_text("\n".join(lines) + "\n")
