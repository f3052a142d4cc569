"""RigNet rig_info files (rig_lightning/io/rignet.py): round trips and one clear error per bad file."""

import numpy as np
import pytest

from rig_lightning.io.mesh import RigFileError
from rig_lightning.io.rignet import read_rig_info, read_rignet, write_rig_info
from rig_lightning.rig import Rig

GOOD = """joints hips 0.0 0.5 0.0
joints spine 0.0 0.8 0.0
joints arm_r 0.3 0.8 0.0
root hips
skin 0 hips 1.0
skin 1 hips 0.5 spine 0.5
skin 2 spine 0.25 arm_r 0.75
hier hips spine
hier spine arm_r
"""


def rig_file(tmp_path, text, name="12.txt"):
    folder = tmp_path / "rig_info"
    folder.mkdir(exist_ok=True)
    path = folder / name
    path.write_text(text)
    return path


def line_of(text, prefix):
    return next(n for n, line in enumerate(text.splitlines(), 1) if line.startswith(prefix))


def test_read_good_file(tmp_path):
    rig = read_rig_info(rig_file(tmp_path, GOOD))
    assert rig.names == ["hips", "spine", "arm_r"]
    np.testing.assert_array_equal(rig.parents, [-1, 0, 1])
    np.testing.assert_allclose(rig.joints[2], [0.3, 0.8, 0.0])
    np.testing.assert_allclose(rig.weights, [[1, 0, 0], [0.5, 0.5, 0], [0, 0.25, 0.75]])


def test_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(0)
    parents = np.array([-1, 0, 1, 1, 0, 4, 2])
    weights = rng.random((40, 7)) * (rng.random((40, 7)) < 0.4)
    weights[:, 0] += 0.01
    weights /= weights.sum(1, keepdims=True)
    rig = Rig(rng.normal(size=(7, 3)), parents, [f"bone {k}" for k in range(7)], weights)
    path = tmp_path / "out_rig.txt"
    write_rig_info(path, rig)
    back = read_rig_info(path, num_vertices=40)
    np.testing.assert_array_equal(back.joints, rig.joints)  # 9 significant digits: float32 exact
    np.testing.assert_array_equal(back.parents, rig.parents)
    np.testing.assert_allclose(back.weights, rig.weights, atol=1e-6)
    assert back.names == [f"bone_{k}" for k in range(7)]  # whitespace replaced


def test_read_rignet_pair(tmp_path):
    (tmp_path / "obj").mkdir()
    obj = tmp_path / "obj" / "12.obj"
    obj.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    mesh = read_rignet(obj, rig_file(tmp_path, GOOD))
    assert mesh.vertices.shape == (3, 3) and mesh.rig.weights.shape == (3, 3) and mesh.notes == []


BAD = {
    "unknown joint": (
        GOOD.replace("skin 2 spine", "skin 2 arm_l"),
        "skin 2",
        "skin line names unknown joint 'arm_l'",
    ),
    "unknown hier joint": (
        GOOD.replace("hier spine arm_r", "hier spine arm_x"),
        "hier spine",
        "unknown joint 'arm_x'",
    ),
    "cycle": (
        GOOD.replace("joints arm_r 0.3 0.8 0.0", "joints arm_r 0.3 0.8 0.0\njoints a 0 0 0\njoints b 0 0 0")
        + "hier a b\nhier b a\n",
        "hier b a",
        "cycle: following the parents of joint 'a' never reaches the root",
    ),
    "two roots": (
        GOOD.replace("hier spine arm_r\n", ""),
        "joints arm_r",
        "several roots: joint 'arm_r' has no parent",
    ),
    "two root lines": (
        GOOD.replace("root hips", "root hips\nroot spine"),
        "root spine",
        "a second root line",
    ),
    "second parent": (GOOD + "hier hips arm_r\n", "hier hips arm_r", "joint 'arm_r' gets a second parent"),
    "root with parent": (GOOD + "hier spine hips\n", "hier spine hips", "gives the root 'hips' a parent"),
    "NaN joint": (GOOD.replace("0.3 0.8 0.0", "0.3 nan 0.0"), "joints arm_r", "is nan, not a finite number"),
    "malformed number": (GOOD.replace("0.25", "0.2.5"), "skin 2", "malformed number '0.2.5'"),
    "negative weight": (GOOD.replace("hips 0.5 spine 0.5", "hips 1.5 spine -0.5"), "skin 1", "is negative"),
    "weights off": (
        GOOD.replace("spine 0.25", "spine 0.05"),
        "skin 2",
        "skin weights of vertex 2 sum to 0.8000, not 1",
    ),
    "truncated line": (
        GOOD[: GOOD.index("arm_r 0.75") + 5],
        "skin 2",
        "skin line needs a vertex id and NAME WEIGHT pairs",
    ),
    "duplicate joint": (
        GOOD.replace("joints spine", "joints hips"),
        "joints hips 0.0 0.8",
        "joint 'hips' is defined twice",
    ),
    "vertex out of range": (
        GOOD.replace("skin 2 ", "skin 9 "),
        "skin 9",
        "vertex 9, outside the mesh's 3 vertices",
    ),
    "unknown record": (GOOD + "bone a b\n", "bone", "unknown record 'bone'"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_files_give_file_and_line(tmp_path, case):
    text, line_prefix, message = BAD[case]
    path = rig_file(tmp_path, text)
    with pytest.raises(RigFileError) as caught:
        read_rig_info(path, num_vertices=3)
    error = caught.value
    assert isinstance(error, ValueError)
    assert error.line == line_of(text, line_prefix), str(error)
    assert str(error).startswith(f"{path}:{error.line}: ")
    assert message in str(error)


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "no joints lines (empty or truncated file?)"),
        (GOOD.split("root")[0], "no root line"),
        (
            GOOD.replace("skin 2 spine 0.25 arm_r 0.75\n", ""),
            "vertex 2 has no skin line (1 of 3 vertices have none",
        ),
    ],
)
def test_bad_files_without_a_line(tmp_path, text, message):
    path = rig_file(tmp_path, text)
    with pytest.raises(RigFileError) as caught:
        read_rig_info(path, num_vertices=3)
    assert str(caught.value) == f"{path}: {message}" or str(caught.value).startswith(f"{path}: {message}")


def test_message_format_matches_the_brief(tmp_path):
    text = GOOD.replace("skin 2 spine", "skin 2 arm_l")
    path = rig_file(tmp_path, text)
    with pytest.raises(RigFileError) as caught:
        read_rig_info(path)
    assert str(caught.value) == f"{path}:7: skin line names unknown joint 'arm_l'"


def test_renormalisation_within_tolerance_is_noted(tmp_path):
    path = rig_file(tmp_path, GOOD.replace("spine 0.25", "spine 0.245"))
    with pytest.raises(RigFileError, match="sum to 0.9950"):
        read_rig_info(path)  # strict by default
    notes = []
    rig = read_rig_info(path, renormalize_tolerance=0.01, notes=notes)
    np.testing.assert_allclose(rig.weights.sum(1), 1, atol=1e-6)
    assert notes and "renormalised the skin weights of 1 of 3 vertices" in notes[0]


def test_missing_file(tmp_path):
    with pytest.raises(RigFileError, match="cannot read the file"):
        read_rig_info(tmp_path / "nope.txt")


def test_writer_refuses_clashing_names(tmp_path):
    rig = Rig(np.zeros((2, 3)), [-1, 0], ["a b", "a_b"])
    with pytest.raises(ValueError, match="not unique"):
        write_rig_info(tmp_path / "x.txt", rig)
