"""SuperTuxKart SPM meshes (rig_lightning/io/spm.py), on tiny files written here."""

import struct

import numpy as np
import pytest

from rig_lightning.io.mesh import RigFileError
from rig_lightning.io.readers import read_rigged
from rig_lightning.io.spm import read_spm

QUARTER_TURN_Z = (0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4))  # x y z w


def text(value: str) -> bytes:
    return struct.pack("<B", len(value)) + value.encode()


IDENTITY = ((0, 0, 0), (0, 0, 0, 1), (1, 1, 1))


def spm_bytes(kind=1, skin=None, frames=None, parents=(-1, 0, 0), used=2, bind_frame=0) -> bytes:
    """A square of 4 vertices (2 triangles) with normals and colours, one textured material, and
    an armature of 3 joints (the first `used` skin) posed by `frames`: (frame, per joint its
    local location, quaternion and scale)."""
    skin = skin or [((0, -1, -1, -1), (1, 0, 0, 0))] * 2 + [((0, 1, -1, -1), (0.5, 0.5, 0, 0))] * 2
    frames = frames or [(0, [IDENTITY] * 3)]
    data = b"SP" + struct.pack("<BB", (1 << 3) | kind, 0b011) + struct.pack("<6f", *[0] * 6)
    data += struct.pack("<H", 1) + text("skin.png") + text("")
    data += struct.pack("<HH", 1, 1) + struct.pack("<IIH", 4, 6, 0)
    for k, (x, y) in enumerate([(0, 0), (1, 0), (1, 1), (0, 1)]):
        data += struct.pack("<3f", x, y, 0) + b"\0" * 4  # position, packed normal
        data += struct.pack("<B", 128) if k % 2 else struct.pack("<4B", 7, 1, 2, 3)  # white or rgb
        data += struct.pack("<2e", 0.5, 0.5)  # uv
        if kind == 1:
            ids, weights = skin[k]
            data += struct.pack("<4h", *ids) + struct.pack("<4e", *weights)
    data += struct.pack("<6B", 0, 1, 2, 0, 2, 3)  # 4 vertices: u8 indices
    if kind != 1:
        return data
    lrs = lambda joint: struct.pack("<10f", *joint[0], *joint[1], *joint[2])  # noqa: E731
    data += struct.pack("<BHHH", 1, bind_frame, used, 3) + b"".join(text(f"j{k}") for k in range(3))
    data += lrs(((9, 9, 9), (0, 0, 0, 1), (2, 2, 2))) * 3  # inverse bind matrices, not read
    data += struct.pack("<3h", *parents) + struct.pack("<H", len(frames))
    for frame, joints in frames:
        data += struct.pack("<H", frame) + b"".join(lrs(joint) for joint in joints)
    return data


def test_joints_are_posed_at_the_bind_frame_and_helpers_pruned(tmp_path):
    # j0 at (1, 2, 3) turned a quarter about z; j1 one up in j0's frame: (1, 2, 3) + (-1, 0, 0)
    joints = [((1, 2, 3), QUARTER_TURN_Z, (1, 1, 1)), ((0, 1, 0), *IDENTITY[1:]), ((5, 5, 5), *IDENTITY[1:])]
    path = tmp_path / "kart.spm"
    path.write_bytes(spm_bytes(frames=[(0, joints)]))
    mesh = read_rigged(path)
    np.testing.assert_allclose(mesh.rig.joints, [(1, 2, 3), (0, 2, 3)], atol=1e-6)
    np.testing.assert_allclose(mesh.rig.weights, [[1, 0], [1, 0], [0.5, 0.5], [0.5, 0.5]])
    assert mesh.rig.names == ["j0", "j1"]
    np.testing.assert_array_equal(mesh.rig.parents, [-1, 0])
    assert mesh.notes == ["pruned 1 helper bones without skin weight: j2"]


def test_bind_frame_between_frames_is_interpolated(tmp_path):
    # halfway: j0 at (1, 0, 0) turned 45 degrees, so j1 = (1 - sin 45, cos 45, 0)
    start = [IDENTITY, ((0, 1, 0),) + IDENTITY[1:], IDENTITY]
    end = [((2, 0, 0), QUARTER_TURN_Z, (1, 1, 1)), ((0, 1, 0),) + IDENTITY[1:], IDENTITY]
    path = tmp_path / "wave.spm"
    path.write_bytes(spm_bytes(frames=[(0, start), (10, end)], bind_frame=5))
    half = np.sqrt(0.5)
    np.testing.assert_allclose(read_spm(path).rig.joints, [(1, 0, 0), (1 - half, half, 0)], atol=1e-6)
    path.write_bytes(spm_bytes(frames=[(0, start), (10, end)], bind_frame=30))  # past the end: the last frame
    np.testing.assert_allclose(read_spm(path).rig.joints, [(2, 0, 0), (1, 0, 0)], atol=1e-6)


def test_unskinned_vertices_are_left_out_with_their_faces(tmp_path):
    skin = [((0, -1, -1, -1), (1, 0, 0, 0))] * 3 + [((-1, -1, -1, -1), (0, 0, 0, 0))]
    path = tmp_path / "car.spm"
    path.write_bytes(spm_bytes(skin=skin, parents=(-1, 0, 0)))
    mesh = read_spm(path)
    assert len(mesh.vertices) == 3 and mesh.faces.tolist() == [[0, 1, 2]]
    assert "left out 1 of 4 vertices without skin weight and the 1 faces that use them" in mesh.notes


def test_several_weighted_roots_static_and_truncated(tmp_path):
    path = tmp_path / "a.spm"
    path.write_bytes(spm_bytes(parents=(-1, -1, 0)))
    with pytest.raises(RigFileError, match="several roots: 'j0', 'j1'"):
        read_spm(path)
    path.write_bytes(spm_bytes(kind=2))
    with pytest.raises(RigFileError, match="no armature"):
        read_spm(path)
    path.write_bytes(spm_bytes()[:-30])
    with pytest.raises(RigFileError, match="truncated") as error:
        read_spm(path)
    assert str(error.value).startswith(str(path))
    path.write_bytes(spm_bytes(skin=[((3, -1, -1, -1), (1, 0, 0, 0))] * 4))
    with pytest.raises(RigFileError, match="vertex 0 names joint past the 2 skinning joints"):
        read_spm(path)
