"""Blender's automatic weights ("bone heat") for a GT skeleton, the skinning baseline of the report.

`bone_heat_weights(meshes, python)` writes the meshes and skeletons to a temporary .npz, runs this
file as a script under `python` (an interpreter that has `bpy`, the [blender] extra) and reads the
weights back. The child builds, for each mesh, an armature with one Blender bone per GT bone (the
bone from joint k to its child c belongs to joint k, as the GT's weight column k moves the bones
to k's children), plus one bone past each leaf joint, along its parent's bone and half its
length (a leaf joint's column moves what lies beyond it; Blender's own leaf bones extend past
their joint alike). It parents the mesh with `parent_set(type="ARMATURE_AUTO")` and sums each
vertex's weights of a joint's bones into that joint's column.

Coincident vertices are welded first (game assets split their vertices along UV seams, and bone
heat treats each piece as an island of its own, often leaving it unweighted), as an artist merges
by distance before parenting; every vertex then takes its welded vertex's weights. Rows are
normalised to sum 1, as the Armature modifier divides by a vertex's total weight when it
deforms. Bone heat leaves a vertex unweighted where no bone's heat reaches it (typically a
separate piece no bone lies in): such a row stays all zero, so it is scored as the whole GT weight
missed (L1 1 for that vertex), and the count of such vertices is returned with the weights.

The child runs in a process of its own for every batch, as `rig_lightning.io.blender` runs bpy:
the scene is global state, and bpy's exit handlers can hang the interpreter (it leaves with
`os._exit`). Blender's stdout (its "Bone Heat Weighting" warnings) is not parsed.
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

LEAF_FRACTION = 0.5  # a leaf bone's length, as a fraction of its parent bone's
MIN_BONE = 1e-3  # Blender deletes zero-length bones: shorter ones are lengthened to this (metric frame)
CHILD_TIMEOUT = 3600.0  # seconds for one batch of meshes
WELD_DECIMALS = 6  # vertices equal to 1e-6 (metric frame) are one vertex for Blender


def weld(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Coincident vertices merged: (welded vertices (W, 3), their faces without the ones that
    collapsed, and for each input vertex its welded vertex's index (V,))."""
    welded, inverse = np.unique(
        np.round(np.asarray(vertices, np.float64), WELD_DECIMALS), axis=0, return_inverse=True
    )
    inverse = inverse.reshape(-1)
    corners = inverse[np.asarray(faces, np.int64)]
    kept = (
        (corners[:, 0] != corners[:, 1]) & (corners[:, 1] != corners[:, 2]) & (corners[:, 0] != corners[:, 2])
    )
    return welded, corners[kept], inverse


def bone_segments(joints: np.ndarray, parents: np.ndarray) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """(owner joint, head, tail) of every Blender bone built for a skeleton: one per GT bone,
    owned by its parent joint, and one past each leaf joint (a lone root gets a bone upward)."""
    joints = np.asarray(joints, np.float64)
    segments = []
    for k in range(len(joints)):
        children = np.flatnonzero(parents == k)
        for c in children:
            segments.append((k, joints[k], joints[c]))
        if len(children) == 0:
            if parents[k] >= 0:
                along = joints[k] - joints[parents[k]]
                tail = joints[k] + LEAF_FRACTION * along
            else:
                tail = joints[k] + np.array([0.0, 0.1, 0.0])
            segments.append((k, joints[k], tail))
    fixed = []
    for owner, head, tail in segments:
        length = np.linalg.norm(tail - head)
        if length < MIN_BONE:
            direction = (tail - head) / length if length > 0 else np.array([0.0, 1.0, 0.0])
            tail = head + MIN_BONE * direction
        fixed.append((owner, head, tail))
    return fixed


def bone_heat_weights(
    meshes: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]], python: str
) -> list[tuple[np.ndarray, int] | str]:
    """For each (vertices, faces, joints, parents) in the metric frame: (weights (V, K) with rows
    summing to 1 or all zero, the count of unweighted vertices), or the reason it failed."""
    from rig_lightning.io.external import run_tool
    from rig_lightning.io.mesh import RigFileError

    with tempfile.TemporaryDirectory(prefix="bone_heat_") as folder:
        source, target = Path(folder) / "meshes.npz", Path(folder) / "weights.npz"
        arrays, inverses = {}, []
        for i, (vertices, faces, joints, parents) in enumerate(meshes):
            welded, welded_faces, inverse = weld(vertices, faces)
            inverses.append(inverse)
            arrays |= {
                f"vertices_{i}": welded,
                f"faces_{i}": welded_faces,
                f"joints_{i}": np.asarray(joints, np.float64),
                f"parents_{i}": np.asarray(parents, np.int64),
            }
        np.savez(source, count=len(meshes), **arrays)
        try:
            run_tool(
                [python, __file__, str(source), str(target)], source, "Blender (bone heat)", CHILD_TIMEOUT
            )
        except RigFileError as error:
            return [f"bone heat: {error.reason}"] * len(meshes)
        done = np.load(target)
        results = []
        for i in range(len(meshes)):
            if f"error_{i}" in done:
                results.append(f"bone heat: {done[f'error_{i}']}")
                continue
            weights = done[f"weights_{i}"][inverses[i]]
            total = weights.sum(1, keepdims=True)
            normalised = np.divide(weights, total, out=np.zeros_like(weights), where=total > 0)
            results.append((normalised.astype(np.float32), int((total[:, 0] <= 0).sum())))
        return results


# ---------------------------------------------------------------------------------------------
# The child process (imports bpy)


def _rig_one(
    bpy, vertices: np.ndarray, faces: np.ndarray, joints: np.ndarray, parents: np.ndarray
) -> np.ndarray:
    """Raw automatic weights (V, K) of one mesh, summed per owner joint."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    mesh = bpy.data.meshes.new("mesh")
    mesh.from_pydata(vertices.tolist(), [], faces.tolist())
    mesh.update()
    body = bpy.data.objects.new("mesh", mesh)
    armature = bpy.data.objects.new("armature", bpy.data.armatures.new("armature"))
    scene = bpy.context.scene
    scene.collection.objects.link(body)
    scene.collection.objects.link(armature)
    bpy.context.view_layer.objects.active = armature
    bpy.ops.object.mode_set(mode="EDIT")
    owners = {}
    for index, (owner, head, tail) in enumerate(bone_segments(joints, parents)):
        bone = armature.data.edit_bones.new(f"bone_{index}")
        bone.head, bone.tail = head.tolist(), tail.tolist()
        owners[bone.name] = owner
    bpy.ops.object.mode_set(mode="OBJECT")
    for obj in bpy.data.objects:
        obj.select_set(True)
    bpy.context.view_layer.objects.active = armature
    result = bpy.ops.object.parent_set(type="ARMATURE_AUTO")
    if "FINISHED" not in result:
        raise RuntimeError("parent_set(ARMATURE_AUTO) did not finish")
    column = {group.index: owners[group.name] for group in body.vertex_groups if group.name in owners}
    weights = np.zeros((len(vertices), len(joints)), np.float64)
    for vertex in body.data.vertices:
        for element in vertex.groups:
            if element.group in column:
                weights[vertex.index, column[element.group]] += element.weight
    return weights


def main(source: str, target: str) -> None:
    try:
        import bpy
    except ImportError:
        print(
            'bone heat needs bpy: pip install "bpy==4.5.*" (numpy<2; a virtual environment)', file=sys.stderr
        )
        os._exit(1)
    data = np.load(source)
    out = {}
    for i in range(int(data["count"])):
        try:
            out[f"weights_{i}"] = _rig_one(
                bpy, data[f"vertices_{i}"], data[f"faces_{i}"], data[f"joints_{i}"], data[f"parents_{i}"]
            )
        except Exception as error:  # noqa: BLE001 - one mesh's failure is reported, the batch goes on
            out[f"error_{i}"] = np.array(f"{type(error).__name__}: {error}".splitlines()[0])
    np.savez(target, **out)
    shutil.rmtree(bpy.app.tempdir, ignore_errors=True)  # what the skipped exit handlers would remove
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)  # bpy's exit handlers can hang the interpreter's shutdown


if __name__ == "__main__":
    main(*sys.argv[1:3])
