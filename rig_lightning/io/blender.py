"""FBX and COLLADA through Blender's Python module (`bpy`, the optional `[blender]` extra).

- `read_with_blender(path, tolerance)`: Blender imports the file (FBX, COLLADA .dae) and exports
  it as a GLB with its armature and skin, which `read_gltf` reads (docs/converting.md).
- `write_fbx(glb, fbx, preset)`: Blender imports one of our GLBs and exports it as FBX, with the
  options of `FBX_PRESETS` (docs/downstream.md).

Both run `python -m rig_lightning.io.blender` in a child process (`io.external.run_tool`):
Blender's importers can crash on a damaged file, and its scene is global state that would leak
from one file into the next. The child prints each note on a line starting with `NOTE` and, on
failure, the reason as its last line on stderr.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
from pathlib import Path

import numpy as np

from .external import read_through_glb, run_tool
from .mesh import RigFileError, RiggedMesh, settle_weight_sums

NOTE = "rig_lightning note: "
INSTALL = 'pip install "rig-lightning[blender]" (bpy, Blender 4.5 as a Python module)'

# bpy.ops.export_scene.fbx options. Every preset: only the armature and meshes, no animation,
# no "_end" leaf bones (they would be unweighted extra joints), only deforming bones, and
# per-face smoothing groups (Unity and Unreal warn without them). The file's axis header is
# -Z forward, Y up (FBX's usual system); importers that read it (Blender, Unity, Unreal, Maya)
# turn it into their own axes, so the rig stands the same way up in each.
_COMMON = {
    "object_types": {"ARMATURE", "MESH"},
    "bake_anim": False,
    "add_leaf_bones": False,
    "use_armature_deform_only": True,
    "mesh_smooth_type": "FACE",
    "axis_forward": "-Z",
    "axis_up": "Y",
}
FBX_PRESETS: dict[str, dict] = {
    "blender": {**_COMMON},
    # scale and axis conversion baked into the data: Unity shows scale 1 and no -90 degree root
    "unity": {**_COMMON, "apply_scale_options": "FBX_SCALE_ALL", "bake_space_transform": True},
    # Blender's default scaling, spelled out: the header's centimetre is Unreal's own unit
    "unreal": {**_COMMON, "apply_scale_options": "FBX_SCALE_NONE", "apply_unit_scale": True},
}
ARMATURE_NAME = {"unreal": "Armature"}  # Unreal takes an armature of this name as the scene root, not a bone


def read_with_blender(path: Path, tolerance: float) -> RiggedMesh:
    """The rigged mesh of an FBX or COLLADA file, read by Blender and then by `read_gltf`."""

    def convert(glb: Path) -> list[str]:
        output = run_tool(_child("to-glb", path, glb, str(tolerance)), path, "Blender")
        return [line[len(NOTE) :] for line in output.splitlines() if line.startswith(NOTE)]

    return read_through_glb(Path(path), tolerance, convert)


def write_fbx(glb: Path, fbx: Path, preset: str = "blender") -> None:
    """Write `fbx` from one of our GLBs (`write_gltf`) with the options of `FBX_PRESETS[preset]`."""
    if preset not in FBX_PRESETS:
        raise ValueError(f"unknown FBX preset {preset!r}; one of {', '.join(FBX_PRESETS)}")
    run_tool(_child("to-fbx", glb, fbx, preset), Path(glb), "Blender")


def _child(*args) -> list[str]:
    return [sys.executable, "-m", "rig_lightning.io.blender", *map(str, args)]


# ---------------------------------------------------------------------------------------------
# The child process (imports bpy)


def _import(bpy, path: Path) -> None:
    """Replace Blender's scene with the contents of `path`."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    suffix = path.suffix.lower()
    if suffix == ".fbx":
        result = bpy.ops.import_scene.fbx(filepath=str(path), use_anim=False)
    elif suffix == ".dae":
        result = bpy.ops.wm.collada_import(filepath=str(path))
    elif suffix in (".glb", ".gltf"):
        result = bpy.ops.import_scene.gltf(filepath=str(path), bone_heuristic="TEMPERANCE")
    else:
        raise RigFileError(path, None, f"Blender is not asked to read {suffix!r} files")
    if "FINISHED" not in result:
        raise RigFileError(path, None, "Blender's importer did not read it")
    if not bpy.data.objects:  # the COLLADA importer accepts any XML and makes nothing of it
        raise RigFileError(path, None, f"Blender found nothing in it (not a {suffix[1:].upper()} scene?)")


def _check_weight_sums(bpy, path: Path, tolerance: float) -> list[str]:
    """The weight-sum rule (`settle_weight_sums`) on each mesh an armature deforms, as Blender
    holds it: its glTF exporter renormalises every vertex, so a bad sum would go unseen."""
    notes: list[str] = []
    for obj in bpy.data.objects:
        armatures = [m.object for m in obj.modifiers if m.type == "ARMATURE" and m.object is not None]
        if obj.type != "MESH" or not armatures:
            continue
        bones = {bone.name for armature in armatures for bone in armature.data.bones if bone.use_deform}
        deforming = {group.index for group in obj.vertex_groups if group.name in bones}
        sums = [sum(g.weight for g in v.groups if g.group in deforming) for v in obj.data.vertices]
        mesh_notes: list[str] = []
        try:  # the rule needs only each row's sum
            settle_weight_sums(np.asarray(sums, np.float64).reshape(-1, 1), path, tolerance, mesh_notes)
        except RigFileError as error:
            raise RigFileError(path, None, f"mesh {obj.name!r}: {error.reason}") from None
        notes += [f"mesh {obj.name!r}: {note}" for note in mesh_notes]
    return notes


def _to_glb(bpy, source: Path, glb: Path, tolerance: float) -> list[str]:
    _import(bpy, source)
    notes = _check_weight_sums(bpy, source, tolerance)
    bpy.ops.export_scene.gltf(
        filepath=str(glb),
        export_format="GLB",
        export_animations=False,
        export_all_influences=True,  # every weight, not Blender's default 4 per vertex
        export_materials="NONE",
        export_morph=False,
    )
    return notes


def _to_fbx(bpy, glb: Path, fbx: Path, preset: str) -> list[str]:
    _import(bpy, glb)
    for armature in [o for o in bpy.data.objects if o.type == "ARMATURE"]:
        shapes = {bone.custom_shape for bone in armature.pose.bones} - {None}
        for bone in armature.pose.bones:  # the glTF importer's bone display shapes, not our mesh
            bone.custom_shape = None
        for shape in shapes:
            bpy.data.objects.remove(shape)
        armature.name = ARMATURE_NAME.get(preset, armature.name)
    bpy.ops.export_scene.fbx(filepath=str(fbx), **FBX_PRESETS[preset])
    return []


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m rig_lightning.io.blender")
    parser.add_argument("command", choices=["to-glb", "to-fbx"])
    parser.add_argument("source", type=Path)
    parser.add_argument("target", type=Path)
    parser.add_argument("option", help="to-glb: the weight-sum tolerance; to-fbx: the preset")
    args = parser.parse_args(argv)
    try:
        import bpy
    except ImportError:
        _exit(f"reading it needs bpy: {INSTALL}")
    try:
        if args.command == "to-glb":
            notes = _to_glb(bpy, args.source, args.target, float(args.option))
        else:
            notes = _to_fbx(bpy, args.source, args.target, args.option)
    except RigFileError as error:
        _exit(error.reason, bpy)
    except Exception as error:  # Blender's importers raise RuntimeError("Error: ...") and more
        message = str(error).strip().splitlines()
        _exit(f"Blender could not read it ({message[0] if message else type(error).__name__})", bpy)
    for note in notes:
        print(NOTE + note)
    _exit(None, bpy)


def _exit(reason: str | None, bpy=None) -> None:
    """Leave at once (bpy's exit handlers can hang the interpreter's shutdown), removing the
    temporary folder Blender made, which those handlers would have removed."""
    if reason:
        print(reason, file=sys.stderr)
    sys.stdout.flush()
    sys.stderr.flush()
    if bpy is not None:
        shutil.rmtree(bpy.app.tempdir, ignore_errors=True)
    os._exit(1 if reason else 0)


if __name__ == "__main__":
    main()
