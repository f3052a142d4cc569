"""benchmarks/rig_speed.py: the mesh it times is the creature it says, as `rig` reads it."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

from rig_lightning.io.mesh import load_mesh

REPO = Path(__file__).resolve().parents[2]


def load_rig_speed():
    sys.path.insert(0, str(REPO / "benchmarks"))  # it imports its sibling harness.py
    try:
        spec = importlib.util.spec_from_file_location("rig_speed", REPO / "benchmarks" / "rig_speed.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module
    finally:
        sys.path.remove(str(REPO / "benchmarks"))


def test_the_creature_is_subdivided_to_the_vertices_asked(tmp_path):
    rig_speed = load_rig_speed()
    path = tmp_path / "creature.obj"
    num_vertices, num_faces = rig_speed.creature_obj(path, 10000)
    vertices, faces = load_mesh(path)
    assert (len(vertices), len(faces)) == (num_vertices, num_faces)
    assert 10000 <= num_vertices <= 10002  # the last face subdivided adds up to 3 midpoints
    # fewer than the generator's own: its mesh unchanged
    small, _ = rig_speed.creature_obj(tmp_path / "small.obj", 100)
    assert 100 < small < 10000
