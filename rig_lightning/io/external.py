"""Readers that let another program turn a file into a GLB, then read it with `read_gltf`.

Blender (`io.blender`) and Assimp (`io.assimp`) read formats we do not parse ourselves. Each runs
in a child process with a time limit, so a file that crashes or hangs the program costs that one
file, not a `rig-data convert` run: any failure becomes one `RigFileError` naming the file.
"""

from __future__ import annotations

import signal
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path

from .gltf import read_gltf
from .mesh import RigFileError, RiggedMesh

TOOL_TIMEOUT = 600.0  # seconds per file; large FBX scenes import in well under a minute


def run_tool(
    command: list[str],
    path: Path,
    tool: str,
    timeout: float = TOOL_TIMEOUT,
    reason_of: Callable[[str], str | None] | None = None,
) -> str:
    """Run `command` (a converter reading `path`); its stdout and stderr together. A non-zero
    exit, a signal or the time limit raise RigFileError naming `path`. The reason is
    `reason_of(output)` where given (a tool whose stderr is a log), else the last line on stderr;
    failing those, the exit code."""
    try:
        done = subprocess.run(command, capture_output=True, text=True, errors="replace", timeout=timeout)
    except subprocess.TimeoutExpired:
        raise RigFileError(path, None, f"{tool} did not finish reading it within {timeout:g} s") from None
    except OSError as error:
        raise RigFileError(path, None, f"cannot run {tool} ({error.strerror})") from None
    output = done.stdout + done.stderr
    if done.returncode == 0:
        return output
    if done.returncode < 0:
        raise RigFileError(path, None, f"{tool} crashed reading it ({signal.Signals(-done.returncode).name})")
    lines = [line.strip() for line in done.stderr.splitlines() if line.strip()]
    reason = reason_of(output) if reason_of else lines[-1] if lines else None
    raise RigFileError(path, None, reason or f"{tool} failed (exit code {done.returncode})")


def read_through_glb(path: Path, tolerance: float, convert: Callable[[Path], list[str]]) -> RiggedMesh:
    """Let `convert(glb)` write `path` as a GLB in a temporary folder and read that with
    `read_gltf`; errors name `path`. The notes `convert` returns come first in the mesh's."""
    if not path.is_file():
        raise RigFileError(path, None, "no such file")
    with tempfile.TemporaryDirectory(prefix="rig_lightning_") as folder:
        glb = Path(folder) / "converted.glb"
        notes = convert(glb)
        try:
            mesh = read_gltf(glb, renormalize_tolerance=tolerance)
        except RigFileError as error:  # the reasons are the file's, the path is ours
            raise RigFileError(path, None, error.reason) from None
    mesh.notes[:0] = notes
    return mesh
