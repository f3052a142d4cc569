"""benchmarks/rig_speed.py: the mesh it times is the creature it says, as `rig` reads it."""

from __future__ import annotations

from rig_lightning.io.mesh import load_mesh
from tests.scripts import script_module

rig_speed = script_module("benchmarks", "rig_speed")


def test_the_creature_is_subdivided_to_the_vertices_asked(tmp_path):
    path = tmp_path / "creature.obj"
    num_vertices, num_faces = rig_speed.creature_obj(path, 10000)
    vertices, faces = load_mesh(path)
    assert (len(vertices), len(faces)) == (num_vertices, num_faces)
    assert 10000 <= num_vertices <= 10002  # the last face subdivided adds up to 3 midpoints
    # fewer than the generator's own: its mesh unchanged
    small, _ = rig_speed.creature_obj(tmp_path / "small.obj", 100)
    assert 100 < small < 10000
