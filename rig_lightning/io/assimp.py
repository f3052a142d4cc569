"""Game and legacy rigged formats through Assimp's command-line tool (the optional `[assimp]` extra).

`read_with_assimp(path, tolerance)` runs `assimp export FILE converted.glb` (the `assimp` program
of the `cmeel-assimp` wheel, else one on PATH such as Debian's `assimp-utils`) and reads the GLB
with `read_gltf`. Why the tool and this wheel (docs/converting.md): it is Assimp 6.0 installed by
pip, the Python bindings on PyPI either expose no bones (`assimp-py`) or need a separately
installed library of a matching version (`pyassimp`, `impasse`), and a child process turns a
crash on a damaged file into one error.

Assimp's glTF writer stores 4 weights per vertex, so the tool is asked to keep each vertex's 4
largest and renormalise them (`-lbw`, as `write_gltf` does); its log says how many it removed
(counted over its own vertices, before identical ones are merged), and that becomes a note.
"""

from __future__ import annotations

import re
import shutil
import sysconfig
from pathlib import Path

from .external import read_through_glb, run_tool
from .mesh import RiggedMesh

# Formats whose Assimp importer reads a skeleton and skin (Assimp 6.0; docs/converting.md)
SUFFIXES = (".x", ".b3d", ".md5mesh", ".iqm", ".mesh", ".mesh.xml", ".smd", ".ms3d", ".ogex", ".pmx")
INSTALL = 'pip install "rig-lightning[assimp]" (the cmeel-assimp wheel; or Debian: apt install assimp-utils)'
_REMOVED = re.compile(r"Removed (\d+) weights")


def tool() -> str | None:
    """The `assimp` program: the one pip installed beside this Python, else one on PATH."""
    beside = Path(sysconfig.get_path("scripts")) / "assimp"
    return str(beside) if beside.is_file() else shutil.which("assimp")


def found() -> bool:
    return tool() is not None


def read_with_assimp(path: Path, tolerance: float) -> RiggedMesh:
    """The rigged mesh of a file Assimp reads, through a GLB that `read_gltf` reads."""

    def convert(glb: Path) -> list[str]:
        # -tri: triangles only; -lbw: the 4 largest weights per vertex; -l: the log (on stderr)
        command = [tool() or "assimp", "export", str(path), str(glb), "-fglb2", "-tri", "-lbw", "-l"]
        log = run_tool(command, path, "assimp", reason_of=_failure)
        removed = sum(int(n) for n in _REMOVED.findall(log))
        note = f"kept the 4 largest skin weights of each vertex (Assimp removed {removed} smaller ones)"
        return [note] if removed else []

    return read_through_glb(Path(path), tolerance, convert)


def _failure(output: str) -> str | None:
    """Assimp's own reason, from its `ERROR: Failed to load file: ...` line."""
    errors = [line.strip() for line in output.splitlines() if line.startswith("ERROR:")]
    return f"Assimp: {errors[-1][len('ERROR:') :].strip()}" if errors else None
