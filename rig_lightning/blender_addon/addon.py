"""Blender's side of the add-on (`rig_lightning_addon/__init__.py` in the zip): rig the selected
meshes with the `rig-lightning rig` program and import the results (docs/blender_addon.md).

Each selected mesh (modifiers applied, world space) is written as an OBJ into a temporary folder,
one child process rigs them all (`job.RigJob`), and each rigged GLB is imported: an armature with
the mesh parented and skinned by vertex groups, in the original's place; the original is hidden.
From the UI the operator is modal (progress bar, Esc cancels); from a script it waits.
"""

import shutil
import tempfile
import time
from pathlib import Path

import bpy
import numpy as np

from . import job

bl_info = {
    "name": "rig_lightning auto-rig",
    "author": "rig_lightning contributors",
    "version": (0, 1, 0),
    "blender": (4, 5, 0),
    "location": "View3D > Sidebar > Rig, and Object > Auto-Rig with rig-lightning",
    "description": "A skeleton and skin weights for the selected meshes, by the rig-lightning program",
    "category": "Rigging",
}
POLL_SECONDS = 0.25  # how often the modal operator looks at the child process


class RigLightningPreferences(bpy.types.AddonPreferences):
    bl_idname = __name__  # the add-on's module name: Blender keys preferences by it

    executable: bpy.props.StringProperty(
        name="rig-lightning program",
        subtype="FILE_PATH",
        description="Path of the rig-lightning program; empty: the one on PATH",
    )
    model: bpy.props.StringProperty(
        name="Model",
        subtype="FILE_PATH",
        description="An exported model folder or a .ckpt; empty: the model shipped with rig_lightning",
    )
    samples: bpy.props.IntProperty(
        name="Samples",
        default=0,
        min=0,
        max=64,
        description="Candidate skeletons per mesh, the most likely kept; 0: the model's own setting",
    )
    seed: bpy.props.IntProperty(name="Seed", default=0, min=0, description="Seeds the sampling")

    def draw(self, context):
        for name in ("executable", "model", "samples", "seed"):
            self.layout.prop(self, name)


def preferences(context) -> RigLightningPreferences:
    return context.preferences.addons[RigLightningPreferences.bl_idname].preferences


def write_obj(obj: bpy.types.Object, depsgraph, path: Path) -> None:
    """The object's evaluated mesh in world space as OBJ `v`/`f` lines, in Blender's vertex order and
    in OBJ's Y-up axes (as Blender's OBJ exporter); the rigged GLB comes back Y-up too (glTF)."""
    evaluated = obj.evaluated_get(depsgraph)
    mesh = evaluated.to_mesh()
    try:
        local = np.empty(len(mesh.vertices) * 3, np.float32)
        mesh.vertices.foreach_get("co", local)
        matrix = np.array(obj.matrix_world, np.float64)
        world = local.reshape(-1, 3) @ matrix[:3, :3].T + matrix[:3, 3]
        mesh.calc_loop_triangles()
        triangles = np.empty(len(mesh.loop_triangles) * 3, np.int64)
        mesh.loop_triangles.foreach_get("vertices", triangles)
    finally:
        evaluated.to_mesh_clear()
    triangles = triangles.reshape(-1, 3)
    if np.linalg.det(matrix[:3, :3]) < 0:  # a mirroring transform turns faces inside out: keep them outward
        triangles = triangles[:, ::-1]
    y_up = np.stack([world[:, 0], world[:, 2], -world[:, 1]], axis=1)
    with open(path, "w") as file:
        np.savetxt(file, y_up, fmt="v %.9g %.9g %.9g")
        np.savetxt(file, triangles + 1, fmt="f %d %d %d")


def import_rigged(glb: Path, name: str) -> bpy.types.Object:
    """Import the rigged GLB of object `name` (hidden then, unless deleted meanwhile); returns the armature."""
    before = set(bpy.data.objects)
    # bones towards their child and no display-shape objects, as io.blender.write_fbx imports it
    bpy.ops.import_scene.gltf(filepath=str(glb), bone_heuristic="TEMPERANCE", disable_bone_shape=True)
    new = [obj for obj in bpy.data.objects if obj not in before]
    armatures = [obj for obj in new if obj.type == "ARMATURE"]
    if len(armatures) != 1:
        raise job.RigJobError(f"{glb}: holds {len(armatures)} armatures, not one")
    (armature,) = armatures
    armature.name = armature.data.name = f"{name} rig"
    for obj in new:
        if obj.type == "MESH":
            obj.name = f"{name} rigged"
    if name in bpy.data.objects:
        bpy.data.objects[name].hide_set(True)
    return armature


class RIG_LIGHTNING_OT_rig(bpy.types.Operator):
    """Rig the selected meshes with rig-lightning: an armature, and the mesh skinned to it"""

    bl_idname = "rig_lightning.rig"
    bl_label = "Auto-Rig with rig-lightning"
    bl_options = {"REGISTER", "UNDO"}  # noqa: RUF012 - Blender reads a plain set

    @classmethod
    def poll(cls, context):
        return context.mode == "OBJECT" and any(obj.type == "MESH" for obj in context.selected_objects)

    def start(self, context) -> None:
        """Write the selected meshes and start the child process (self.run)."""
        settings = preferences(context)
        executable = job.find_executable(bpy.path.abspath(settings.executable))
        self.folder = Path(tempfile.mkdtemp(prefix="rig_lightning_"))
        depsgraph = context.evaluated_depsgraph_get()
        self.sources: dict[Path, str] = {}  # mesh file -> object name (names survive undo steps)
        try:
            for index, obj in enumerate(o for o in context.selected_objects if o.type == "MESH"):
                path = self.folder / f"mesh{index}.obj"
                write_obj(obj, depsgraph, path)
                self.sources[path] = obj.name
            model = bpy.path.abspath(settings.model) if settings.model else ""
            command = job.rig_command(
                executable, list(self.sources), self.folder / "rigged", settings.samples, settings.seed, model
            )
            self.run = job.RigJob(command, self.folder / "rigged")
        except (job.RigJobError, OSError) as error:  # a program that does not start, a full disk
            shutil.rmtree(self.folder, ignore_errors=True)
            raise job.RigJobError(str(error)) from None

    def finish(self, context) -> set[str]:
        """Import what the run made and report it: one line per failed mesh."""
        try:
            result = self.run.result()
            rigged = [import_rigged(glb, self.sources[path]) for path, glb in result.rigged.items()]
        except job.RigJobError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        finally:
            self.run_ended(context)
            shutil.rmtree(self.folder, ignore_errors=True)
        names = {str(path): name for path, name in self.sources.items()}
        errors = [_name_the_object(error, names) for error in result.errors]
        if not rigged:
            self.report({"ERROR"}, f"rig-lightning rigged no mesh: {errors[0] if errors else 'no output'}")
            return {"CANCELLED"}
        for error in errors:
            self.report({"WARNING"}, f"rig-lightning: {error}")
        for obj in context.selected_objects:
            obj.select_set(False)
        for armature in rigged:
            armature.select_set(True)
        context.view_layer.objects.active = rigged[-1]
        bones = ", ".join(f"{a.name} ({len(a.data.bones)} bones)" for a in rigged)
        self.report({"INFO"}, f"rig-lightning: {bones}; {self.run.seconds():.0f} s; originals hidden")
        return {"FINISHED"}

    def run_ended(self, context) -> None:
        """Undo what `invoke` set up in the UI (nothing when called from a script)."""
        context.window_manager.progress_end()
        if getattr(self, "timer", None):
            context.window_manager.event_timer_remove(self.timer)
            context.workspace.status_text_set(None)

    def execute(self, context):  # from a script: wait for the child
        try:
            self.start(context)
        except job.RigJobError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        context.window_manager.progress_begin(0.0, 1.0)
        while self.run.running():
            context.window_manager.progress_update(self.run.fraction)
            time.sleep(POLL_SECONDS)
        return self.finish(context)

    def invoke(self, context, event):  # from the UI: poll the child on a timer, Blender stays usable
        try:
            self.start(context)
        except job.RigJobError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        manager = context.window_manager
        manager.progress_begin(0.0, 1.0)
        self.timer = manager.event_timer_add(POLL_SECONDS, window=context.window)
        manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type == "ESC":
            self.run.cancel()
            self.run_ended(context)
            shutil.rmtree(self.folder, ignore_errors=True)
            self.report({"WARNING"}, "rig-lightning: cancelled")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        if self.run.running():
            context.window_manager.progress_update(self.run.fraction)
            context.workspace.status_text_set(f"{self.run.status()} (Esc cancels)")
            return {"PASS_THROUGH"}
        return self.finish(context)


def _name_the_object(error: str, names: dict[str, str]) -> str:
    """A rig error names its temporary mesh file; say which object it was."""
    for path, name in names.items():
        error = error.replace(path, f"object '{name}'")
    return error


class RIG_LIGHTNING_PT_panel(bpy.types.Panel):
    bl_label = "rig-lightning"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Rig"

    def draw(self, context):
        settings = preferences(context)
        for name in ("samples", "seed"):
            self.layout.prop(settings, name)
        self.layout.operator(RIG_LIGHTNING_OT_rig.bl_idname, icon="ARMATURE_DATA")


def menu_entry(self, context):
    self.layout.operator(RIG_LIGHTNING_OT_rig.bl_idname, icon="ARMATURE_DATA")


CLASSES = (RigLightningPreferences, RIG_LIGHTNING_OT_rig, RIG_LIGHTNING_PT_panel)


def register():
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.VIEW3D_MT_object.append(menu_entry)


def unregister():
    bpy.types.VIEW3D_MT_object.remove(menu_entry)
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
