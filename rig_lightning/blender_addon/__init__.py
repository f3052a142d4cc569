"""The Blender add-on (docs/blender_addon.md): `addon.py` (Blender's side: bpy and the numpy
Blender ships) and `job.py` (the `rig-lightning rig` child process, standard library only)
become the `rig_lightning_addon` package of the zip that `build.py` writes. Nothing here imports
torch: the add-on runs in Blender's Python, rig-lightning in its own environment as a program."""
