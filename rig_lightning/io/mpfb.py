"""MakeHuman (MPFB2) rigs: the base mesh with one of its rigs and that rig's skin weights.

MPFB2's data folder holds the base mesh `3dobjs/base.obj` and, per rig, `rigs/<kind>/rig.<name>.json`
and `rigs/<kind>/weights.<name>.json`. The OBJ is the body (group `body`, the first vertices) and
helper geometry (clothes proxies, eyes, teeth, and small cubes `joint-*` that place the joints).
The rig file maps bone names to their `parent` and `head`, which is placed by a strategy: `CUBE`
(the mean of the vertices of the OBJ group `cube_name`), `VERTEX` (`vertex_index`) or `MEAN` (of
`vertex_indices`); a bone's joint is its head, computed on the base mesh itself (the
`default_position` stored beside it is of another body shape and axis convention). The weights
file maps bone names to `[vertex, weight]` pairs. Only the body is kept; the helpers are left
out, with a note.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from rig_lightning.io.mesh import RigFileError, RiggedMesh, check_mesh, settle_weight_sums
from rig_lightning.io.skinned import skinned_rig

BODY_GROUP = "body"


def read_mpfb(weights_path: str | Path, *, renormalize_tolerance: float = 0.0) -> RiggedMesh:
    """The base mesh's body rigged by the rig of `weights.<name>.json` (its `rig.<name>.json`
    beside it, the mesh at `../../3dobjs/base.obj`); RigFileError for anything missing or broken."""
    weights_path = Path(weights_path)
    name = weights_path.name
    if not (name.startswith("weights.") and name.endswith(".json")):
        raise RigFileError(weights_path, None, "an MPFB weights file is named weights.<rig>.json")
    rig_path = weights_path.with_name("rig." + name[len("weights.") :])
    obj_path = weights_path.parents[2] / "3dobjs" / "base.obj"
    vertices, groups, body_faces = _read_base_obj(obj_path)
    bones = _json(rig_path)
    bones = bones.get("bones", bones)  # newer rig files wrap the bones
    skin = _json(weights_path).get("weights")
    if not isinstance(bones, dict) or not isinstance(skin, dict):
        raise RigFileError(rig_path, None, "expected bones as an object of name: bone")

    names = list(bones)
    index = {bone: k for k, bone in enumerate(names)}
    heads = [bones[name].get("head", {}) for name in names]
    joints = np.array([_head(rig_path, name, head, vertices, groups) for name, head in zip(names, heads)])
    parents = []
    for bone in names:
        parent = bones[bone].get("parent") or None
        if parent is not None and parent not in index:
            raise RigFileError(rig_path, None, f"bone {bone!r} has the unknown parent {parent!r}")
        parents.append(-1 if parent is None else index[parent])

    body = np.unique(body_faces)
    if len(body) == 0 or body[-1] != len(body) - 1:
        raise RigFileError(obj_path, None, f"the {BODY_GROUP!r} group is not the first vertices of the mesh")
    weights = np.zeros((len(body), len(names)), np.float64)
    for bone, pairs in skin.items():
        if bone not in index:
            raise RigFileError(weights_path, None, f"weights for the unknown bone {bone!r}")
        pairs = np.asarray(pairs, np.float64).reshape(-1, 2)
        on_body = pairs[:, 0] < len(body)  # helper geometry carries weights too
        np.add.at(weights[:, index[bone]], pairs[on_body, 0].astype(np.int64), pairs[on_body, 1])
    helpers = len(vertices) - len(body)
    notes = [f"left out the {helpers} vertices of the helper geometry (kept group {BODY_GROUP!r})"]
    weights = settle_weight_sums(weights, weights_path, renormalize_tolerance, notes)
    rig = skinned_rig(weights_path, joints, parents, names, weights, notes)
    mesh_vertices = vertices[: len(body)].astype(np.float32)
    check_mesh(mesh_vertices, body_faces, obj_path)
    return RiggedMesh(mesh_vertices, body_faces, rig, notes)


def _json(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as error:
        raise RigFileError(path, None, f"not a readable JSON file ({error})") from None


def _read_base_obj(path: Path) -> tuple[np.ndarray, dict[str, list[int]], np.ndarray]:
    """Vertices, the vertex ids of each group's faces, and the body's faces fanned to triangles."""
    try:
        lines = path.read_text().splitlines()
    except OSError as error:
        raise RigFileError(path, None, f"cannot read the MPFB base mesh ({error.strerror})") from None
    vertices, groups, body = [], {}, []
    group = None
    for number, line in enumerate(lines, 1):
        tokens = line.split()
        try:
            if tokens[:1] == ["v"]:
                vertices.append([float(t) for t in tokens[1:4]])
            elif tokens[:1] == ["g"]:
                group = " ".join(tokens[1:])
            elif tokens[:1] == ["f"]:
                ids = [int(t.split("/")[0]) - 1 for t in tokens[1:]]
                groups.setdefault(group, []).extend(ids)
                if group == BODY_GROUP:
                    body.extend([ids[0], ids[k], ids[k + 1]] for k in range(1, len(ids) - 1))
        except (ValueError, IndexError):
            raise RigFileError(path, number, f"malformed line {line.strip()!r}") from None
    return np.asarray(vertices, np.float64).reshape(-1, 3), groups, np.asarray(body, np.int32).reshape(-1, 3)


def _head(path: Path, bone: str, head: dict, vertices: np.ndarray, groups: dict) -> np.ndarray:
    strategy = head.get("strategy")
    try:
        if strategy == "CUBE":
            return vertices[np.unique(groups[head["cube_name"]])].mean(0)
        if strategy == "VERTEX":
            return vertices[int(head["vertex_index"])]
        if strategy == "MEAN":
            return vertices[np.asarray(head["vertex_indices"], np.int64)].mean(0)
    except (KeyError, IndexError, ValueError, TypeError) as error:
        reason = f"bone {bone!r}: its {strategy} head names nothing in the mesh ({error})"
        raise RigFileError(path, None, reason) from None
    reason = f"bone {bone!r}: head strategy {strategy!r} is not read (CUBE, VERTEX, MEAN)"
    raise RigFileError(path, None, reason)
