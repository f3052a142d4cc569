"""One `rig-lightning rig` run in a child process, followed while it runs.

Standard library only (no bpy), so that it runs in Blender's Python and is tested outside it. The
child's stdout and stderr are one stream, read by a thread: tqdm's bar (`rig:  50%|...| 1/2 [...]`)
gives the progress, every other line is kept, and the last one is the message of a run that
fails as a whole (the command's one-line usage error, or a traceback's last line). Per-mesh
results and errors come from the run's `summary.json` (docs/downstream.md).
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import threading
import time
from dataclasses import dataclass
from pathlib import Path

EXECUTABLE = "rig-lightning"
SUMMARY_FILE = "summary.json"
_PROGRESS = re.compile(r"rig:\s*\d+%\|[^|]*\|\s*(\d+)/(\d+)")  # tqdm's bar, meshes done / all
_LINE_BREAK = re.compile(r"[\r\n]")  # tqdm redraws its bar after a carriage return


class RigJobError(Exception):
    """A run that could not start or produced nothing; `str()` is one line for Blender's report."""


@dataclass
class RigResult:
    """What a finished run made: the rigged GLB of each input file, and one line per failed input."""

    rigged: dict[Path, Path]
    errors: list[str]


def find_executable(setting: str = "") -> str:
    """The rig-lightning program: `setting` (a path) when given, else `rig-lightning` on PATH."""
    if setting:
        path = Path(setting).expanduser()
        if not path.is_file():
            raise RigJobError(f"{path}: no such program (the add-on preference 'rig-lightning program')")
        return str(path)
    found = shutil.which(EXECUTABLE)
    if found is None:
        raise RigJobError(
            f"{EXECUTABLE} is not on PATH: install rig_lightning, or set the path of its "
            f"{EXECUTABLE} program in the add-on's preferences"
        )
    return found


def rig_command(
    executable: str, inputs: list[Path], out: Path, samples: int = 0, seed: int = 0, model: str = ""
) -> list[str]:
    """The `rig-lightning rig` command line for mesh files `inputs`, outputs into folder `out`.
    `samples` 0 and `model` empty leave the choice to rig-lightning (the model's setting, the
    shipped model)."""
    command = [executable, "rig", *map(str, inputs), "--out", str(out), "--seed", str(seed)]
    return command + (["--samples", str(samples)] if samples else []) + (["--model", model] if model else [])


class RigJob:
    """A started `rig-lightning rig` child process writing into `out`."""

    def __init__(self, command: list[str], out: Path):
        self.out = Path(out)
        self.done, self.total = 0, 0  # meshes, from the progress bar
        self.lines: list[str] = []
        self.started = time.monotonic()
        try:
            self._process = subprocess.Popen(
                command,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                creationflags=getattr(subprocess, "CREATE_NO_WINDOW", 0),  # no console window on Windows
            )
        except OSError as error:
            raise RigJobError(f"{command[0]}: cannot start it ({error.strerror or error})") from None
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        pending = ""
        with self._process.stdout:  # closed at the end: Blender runs many jobs in one process
            for chunk in iter(lambda: self._process.stdout.read1(65536), b""):
                *parts, pending = _LINE_BREAK.split(pending + chunk.decode(errors="replace"))
                for part in parts:
                    self._take(part)
        self._take(pending)

    def _take(self, text: str) -> None:
        progress = _PROGRESS.search(text)
        if progress:
            self.done, self.total = int(progress.group(1)), int(progress.group(2))
        elif text.strip():
            self.lines.append(text.strip())

    @property
    def fraction(self) -> float:
        """The share of meshes rigged so far (0 before the first is done)."""
        return self.done / self.total if self.total else 0.0

    def status(self) -> str:
        """One line for Blender's status bar."""
        return f"rig-lightning: {self.done}/{self.total or '?'} meshes rigged, {self.seconds():.0f} s"

    def seconds(self) -> float:
        return time.monotonic() - self.started

    def running(self) -> bool:
        return self._process.poll() is None

    def cancel(self) -> None:
        self._process.terminate()
        self._process.wait()
        self._reader.join()

    def result(self) -> RigResult:
        """Wait for the end; the rigged files and per-input errors from `summary.json`. Raises
        RigJobError with the run's last line when it wrote no summary (it failed as a whole)."""
        code = self._process.wait()
        self._reader.join()
        summary = self.out / SUMMARY_FILE
        if not summary.is_file():
            last = self.lines[-1] if self.lines else "no message"
            raise RigJobError(f"rig-lightning failed (exit code {code}): {last}")
        try:
            entries = json.loads(summary.read_text())["inputs"]
            rigged = {Path(e["input"]): Path(e["outputs"]["glb"]) for e in entries if "error" not in e}
        except (ValueError, KeyError, TypeError) as error:  # a summary of another version, or cut short
            raise RigJobError(f"{summary}: not a rig-lightning summary ({error!r})") from None
        return RigResult(rigged, [e["error"] for e in entries if "error" in e])
