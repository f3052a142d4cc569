"""MuJoCo .skn skins with their MJCF model (rig_lightning/io/mujoco_skin.py), on tiny files written here."""

import struct

import numpy as np
import pytest

from rig_lightning.io.mesh import RigFileError
from rig_lightning.io.readers import read_rigged

MODEL = """<mujoco>
  <asset><skin name="skin" file="assets/critter.skn"/></asset>
  <worldbody>
    <body name="torso">
      <body name="offset"><body name="neck"><body name="head"/></body></body>
      <body name="tail"/>
    </body>
  </worldbody>
</mujoco>"""

VERTICES = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)]
FACES = [(0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)]


def skn_bytes(bones) -> bytes:
    """`bones`: (name, bind position, [(vertex, weight), ...])."""
    data = struct.pack("<4i", len(VERTICES), 0, len(FACES), len(bones))
    data += b"".join(struct.pack("<3f", *v) for v in VERTICES)
    data += b"".join(struct.pack("<3i", *f) for f in FACES)
    for name, position, skin in bones:
        data += name.encode().ljust(40, b"\0") + struct.pack("<3f4f", *position, 1, 0, 0, 0)
        ids, weights = [v for v, _ in skin], [w for _, w in skin]
        data += struct.pack(f"<i{len(skin)}i{len(skin)}f", len(skin), *ids, *weights)
    return data


BONES = [
    ("torso", (0.1, 0.1, 0.1), [(0, 1.0), (1, 0.5)]),
    ("head", (0.0, 0.8, 0.1), [(1, 0.5), (2, 1.0)]),
    ("tail", (0.1, 0.1, 0.7), [(3, 1.0)]),
]


def test_bind_positions_weights_and_body_parents(tmp_path):
    (tmp_path / "critter.xml").write_text(MODEL)
    path = tmp_path / "critter.skn"
    path.write_bytes(skn_bytes(BONES))
    mesh = read_rigged(path)
    assert mesh.rig.names == ["torso", "head", "tail"]
    np.testing.assert_array_equal(mesh.rig.parents, [-1, 0, 0])  # 'offset' and 'neck' are no bones
    y_up = lambda points: [(x, z, -y) for x, y, z in points]  # noqa: E731  MuJoCo is z-up
    np.testing.assert_allclose(mesh.rig.joints, y_up([b[1] for b in BONES]), atol=1e-7)
    np.testing.assert_allclose(mesh.rig.weights, [[1, 0, 0], [0.5, 0.5, 0], [0, 1, 0], [0, 0, 1]])
    np.testing.assert_allclose(mesh.vertices, y_up(VERTICES))


def test_no_model_unknown_body_and_bad_vertex(tmp_path):
    path = tmp_path / "critter.skn"
    path.write_bytes(skn_bytes(BONES))
    with pytest.raises(RigFileError, match="no MJCF model beside it uses this skin"):
        read_rigged(path)
    (tmp_path / "critter.xml").write_text(MODEL)
    path.write_bytes(skn_bytes(BONES[:2] + [("fin", (0, 0, 0), [(3, 1.0)])]))
    with pytest.raises(RigFileError, match="bone 'fin' is no body of critter.xml"):
        read_rigged(path)
    path.write_bytes(skn_bytes(BONES[:2] + [("tail", (0, 0, 0), [(9, 1.0)])]))
    with pytest.raises(RigFileError, match="bone 'tail' moves a vertex outside 0..3"):
        read_rigged(path)
    path.write_bytes(skn_bytes(BONES)[:-6])
    with pytest.raises(RigFileError, match="truncated"):
        read_rigged(path)
