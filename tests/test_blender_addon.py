"""The Blender add-on (docs/blender_addon.md): its zip, the child-process runner (`job`, no bpy),
and the operator in headless Blender rigging a mesh with the real rig-lightning program and the
shipped model (`@pytest.mark.blender`: runs where bpy is installed, the [blender] extra)."""

import ast
import shutil
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

from rig_lightning.blender_addon import job
from rig_lightning.blender_addon.build import ADDON_MODULE, build_addon_zip


def module_imports(source: str) -> set[str]:
    """The top-level names of the absolute imports of a module's source."""
    names = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


def test_the_build_command_writes_an_installable_zip(tmp_path):
    out = tmp_path / "dist" / "addon.zip"
    command = [sys.executable, "-m", "rig_lightning", "addon", "--out"]
    done = subprocess.run([*command, str(out)], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == str(out)
    with zipfile.ZipFile(out) as archive:
        assert sorted(archive.namelist()) == [f"{ADDON_MODULE}/__init__.py", f"{ADDON_MODULE}/job.py"]
        init = archive.read(f"{ADDON_MODULE}/__init__.py").decode()
        runner = archive.read(f"{ADDON_MODULE}/job.py").decode()
    # Blender reads bl_info from the source without running it: a literal at module level
    (info,) = [
        ast.literal_eval(node.value)
        for node in ast.parse(init).body
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", None) == "bl_info"
    ]
    assert info["category"] == "Rigging" and info["blender"] >= (4, 5, 0)
    # no torch nor rig_lightning inside Blender: the standard library, bpy and Blender's numpy only
    assert module_imports(runner) <= set(sys.stdlib_module_names)
    assert module_imports(init) <= set(sys.stdlib_module_names) | {"bpy", "numpy"}
    assert build_addon_zip(tmp_path / "again.zip").read_bytes() == out.read_bytes()  # reproducible
    wrong = subprocess.run(
        [*command, str(tmp_path / "addon.tar")], check=False, capture_output=True, text=True
    )
    assert wrong.returncode == 2 and wrong.stderr.count("\n") == 1 and "must end in .zip" in wrong.stderr


def fake_rig(tmp_path: Path, script: str) -> list[str]:
    """A command standing in for `rig-lightning rig`: `script` runs with `out` (the output folder)
    and `write(text)` (to stderr, flushed, in pieces as a real pipe delivers them) defined."""
    prelude = textwrap.dedent(f"""
        import json, sys, time
        out = {str(tmp_path)!r}
        def write(text):
            for piece in (text[: len(text) // 2], text[len(text) // 2:]):
                sys.stderr.write(piece)
                sys.stderr.flush()
                time.sleep(0.05)
    """)
    return [sys.executable, "-c", prelude + textwrap.dedent(script)]


def test_a_run_follows_the_progress_bar_and_reads_the_summary(tmp_path):
    summary = {
        "inputs": [
            {"input": "/tmp/a/mesh0.obj", "name": "mesh0", "outputs": {"glb": f"{tmp_path}/mesh0.glb"}},
            {
                "input": "/tmp/a/mesh1.obj",
                "name": "mesh1",
                "error": "/tmp/a/mesh1.obj: the mesh has no faces",
            },
        ]
    }
    run = job.RigJob(
        fake_rig(
            tmp_path,
            f"""
        write("rig:   0%|          | 0/2 [00:00<?, ?mesh/s]")
        write("\\rrig:  50%|#####     | 1/2 [00:02<00:02, 2.00s/mesh]")
        write("\\nrig-lightning rig: /tmp/a/mesh1.obj: the mesh has no faces\\n")
        json.dump({summary!r}, open(out + "/summary.json", "w"))
    """,
        ),
        tmp_path,
    )
    result = run.result()
    assert (run.done, run.total, run.fraction) == (1, 2, 0.5)
    assert run.lines == ["rig-lightning rig: /tmp/a/mesh1.obj: the mesh has no faces"]
    assert result.rigged == {Path("/tmp/a/mesh0.obj"): tmp_path / "mesh0.glb"}
    assert result.errors == ["/tmp/a/mesh1.obj: the mesh has no faces"]


def test_a_run_without_a_summary_fails_with_its_last_line(tmp_path):
    run = job.RigJob(
        fake_rig(
            tmp_path,
            """
        write("Traceback (most recent call last):\\n  File x\\n")
        write("rig-lightning rig: --samples and --points must be at least 1\\n")
        sys.exit(2)
    """,
        ),
        tmp_path,
    )
    with pytest.raises(job.RigJobError) as failed:
        run.result()
    assert str(failed.value) == (
        "rig-lightning failed (exit code 2): rig-lightning rig: --samples and --points must be at least 1"
    )


def test_the_program_is_the_setting_or_found_on_path(tmp_path, monkeypatch):
    with pytest.raises(job.RigJobError, match=f"^{tmp_path / 'missing'}: no such program"):
        job.find_executable(str(tmp_path / "missing"))
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(job.RigJobError, match="^rig-lightning is not on PATH"):
        job.find_executable("")
    program = tmp_path / "rig-lightning"
    program.write_text("#!/bin/sh\n")
    program.chmod(0o755)
    assert job.find_executable("") == str(program)
    with pytest.raises(job.RigJobError, match="cannot start it"):
        job.RigJob([str(tmp_path / "missing")], tmp_path)


def test_the_command_line_is_one_the_real_program_takes(tmp_path):
    assert job.rig_command("rl", [Path("/a/x.obj")], Path("/o"), 0, 3) == [
        "rl",
        "rig",
        "/a/x.obj",
        "--out",
        "/o",
        "--seed",
        "3",
    ]
    assert job.rig_command("rl", [Path("x.obj")], Path("o"), 2, 0, "m")[-4:] == [
        "--samples",
        "2",
        "--model",
        "m",
    ]
    # the real program parses it, and reports a missing input in its summary (rigging nothing)
    program = shutil.which("rig-lightning", path=str(Path(sys.executable).parent)) or shutil.which(
        "rig-lightning"
    )
    missing = tmp_path / "missing.obj"
    result = job.RigJob(
        job.rig_command(program, [missing], tmp_path / "out", 1, 0), tmp_path / "out"
    ).result()
    assert result.rigged == {} and len(result.errors) == 1 and result.errors[0].startswith(f"{missing}: ")


def world_vertices(obj) -> np.ndarray:
    matrix = np.array(obj.matrix_world)
    local = np.array([list(v.co) for v in obj.data.vertices])
    return local @ matrix[:3, :3].T + matrix[:3, 3]


@pytest.mark.blender
@pytest.mark.slow  # rig-lightning starts (torch) and rigs with the shipped model: seconds on an idle machine
def test_the_operator_rigs_the_selected_meshes_in_blender(tmp_path, monkeypatch, capfd):
    bpy = pytest.importorskip("bpy")
    import addon_utils

    here = Path(sys.executable).parent  # this environment's program first (CI's blender venv has one)
    program = shutil.which("rig-lightning", path=str(here)) or shutil.which("rig-lightning")
    assert program, "rig-lightning is installed with this package"
    monkeypatch.setenv("BLENDER_USER_SCRIPTS", str(tmp_path / "scripts"))  # install there, not in ~/.config
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.preferences.addon_install(filepath=str(build_addon_zip(tmp_path / "addon.zip")))
    assert (tmp_path / "scripts" / "addons" / ADDON_MODULE / "__init__.py").is_file()

    def fail(error):
        raise error

    assert addon_utils.enable(ADDON_MODULE, default_set=True, handle_error=fail)
    try:
        settings = bpy.context.preferences.addons[ADDON_MODULE].preferences
        bpy.ops.mesh.primitive_uv_sphere_add(segments=16, ring_count=8, location=(1.0, 2.0, 3.0))
        original = bpy.context.active_object
        original.scale = (0.5, 0.5, 2.0)  # a standing ellipsoid, off the origin: the world transform counts
        settings.executable = str(tmp_path / "missing")
        with pytest.raises(RuntimeError, match="missing: no such program"):  # an ERROR report, one line
            bpy.ops.rig_lightning.rig()
        points = bpy.data.objects.new("Points", bpy.data.meshes.new("Points"))  # vertices, no faces
        points.data.from_pydata([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [], [])
        bpy.context.collection.objects.link(points)
        points.select_set(True)
        settings.executable, settings.samples = program, 1
        capfd.readouterr()
        assert bpy.ops.rig_lightning.rig() == {"FINISHED"}  # one mesh rigged, the other a warning
        assert "Warning: rig-lightning: object 'Points': the mesh has no faces" in capfd.readouterr().out
        assert not points.hide_get()

        (armature,) = [obj for obj in bpy.data.objects if obj.type == "ARMATURE"]
        (rigged,) = [obj for obj in bpy.data.objects if obj.type == "MESH" and obj not in (original, points)]
        assert armature.name == "Sphere rig" and rigged.name == "Sphere rigged" and original.hide_get()
        assert rigged.parent is armature
        assert [m.object for m in rigged.modifiers if m.type == "ARMATURE"] == [armature]
        bones = [bone.name for bone in armature.data.bones]
        assert bones and sorted(g.name for g in rigged.vertex_groups) == sorted(bones)
        weights = np.zeros((len(rigged.data.vertices), len(rigged.vertex_groups)))
        for vertex in rigged.data.vertices:
            for group in vertex.groups:
                weights[vertex.index, group.group] = group.weight
        np.testing.assert_allclose(weights.sum(1), 1.0, atol=1e-5)
        # the rigged mesh lies where the original is: Blender -> OBJ (Y up) -> glTF (Y up) -> Blender
        got, expected = world_vertices(rigged), world_vertices(original)
        assert len(got) == len(expected)
        assert np.linalg.norm(got[:, None] - expected[None], axis=2).min(1).max() < 1e-5
    finally:
        addon_utils.disable(ADDON_MODULE, default_set=True)
