"""Get a catalogue package's files onto disk: use the installed package, or download it into the
cache and unpack it there; then unpack the archives inside it (zip, C4Group).

Debian packages: installed ones (`dpkg-query`) are read in place; others are fetched with
`apt-get download` (the package lists must exist: `apt-get update` once) and unpacked with
`dpkg-deb` (only the catalogue's `members`, when given), never installed. PyPI packages: the
installed distribution when its version is the catalogue's, else `pip download --no-deps` of that
version, unzipped. Everything downloaded or unpacked stays in the cache folder and is reused.
"""

from __future__ import annotations

import fnmatch
import importlib.metadata
import shutil
import subprocess
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from .c4group import GroupError, unpack_group
from .catalogue import Package

DONE = ".unpacked"  # written into a folder once unpacking it has finished


class PackageError(RuntimeError):
    """A package that cannot be had; the message says why and what to do."""


@dataclass
class Staged:
    """A package on disk: `root` holds its files (the file system root or site-packages when
    installed), `unpacked` the archives inside it (`<archive path>.d/`, mirroring `root`)."""

    package: Package
    version: str
    root: Path
    unpacked: Path
    origin: str  # "installed" or "downloaded"
    problems: list[str] = field(default_factory=list)  # archives that could not be unpacked

    def bases(self) -> list[Path]:
        """The folders the package's relative paths start from: its root and its unpacked archives."""
        return list(dict.fromkeys([self.root, self.unpacked]))

    def files(self) -> list[tuple[Path, str]]:
        """The package's rigged-asset files as (path, path relative to the package root)."""
        found: dict[str, Path] = {}
        for base in self.bases():
            for pattern in self.package.files:
                for path in base.glob(pattern):
                    if path.is_file():
                        found.setdefault(path.relative_to(base).as_posix(), path)
        return [(found[relative], relative) for relative in sorted(found)]


def stage(package: Package, cache: Path) -> Staged:
    """The package's files on disk, with its archives unpacked; PackageError if it cannot be had."""
    cache = Path(cache)
    staged = _stage_apt(package, cache) if package.registry == "apt" else _stage_pypi(package, cache)
    for archive in package.archives:
        for path in sorted(p for p in staged.root.glob(archive.pattern) if p.is_file()):
            target = staged.unpacked / (path.relative_to(staged.root).as_posix() + ".d")
            if (target / DONE).is_file():
                continue
            try:
                if archive.kind == "zip":
                    _unzip(path, target, archive.members)
                else:
                    unpack_group(path, target, archive.suffixes)
            except (GroupError, zipfile.BadZipFile, OSError) as error:
                staged.problems.append(f"{path}: cannot unpack ({error})")
                continue
            target.mkdir(parents=True, exist_ok=True)  # an archive with nothing to keep leaves it empty
            (target / DONE).write_text("")
    return staged


def _run(command: list[str], what: str, **kwargs) -> str:
    try:
        result = subprocess.run(command, capture_output=True, text=True, check=False, **kwargs)
    except FileNotFoundError:
        raise PackageError(f"{what}: {command[0]} is not installed") from None
    if result.returncode != 0:
        lines = (result.stderr or result.stdout).strip().splitlines()
        raise PackageError(f"{what}: {' '.join(command)} failed: {lines[-1] if lines else result.returncode}")
    return result.stdout


def _stage_apt(package: Package, cache: Path) -> Staged:
    status = subprocess.run(
        ["dpkg-query", "-W", "-f=${db:Status-Status} ${Version}", package.name],
        capture_output=True,
        text=True,
        check=False,
    )
    state, _, version = status.stdout.partition(" ")
    if status.returncode == 0 and state == "installed":
        return Staged(package, version, Path("/"), cache / f"{package.name}_{version}", "installed")
    shown = _run(["apt-cache", "show", "--no-all-versions", package.name], f"{package.name}")
    lines = [line for line in shown.splitlines() if ": " in line and not line[0].isspace()]
    fields = dict(line.split(": ", 1) for line in lines)
    if "Version" not in fields or "Filename" not in fields:
        raise PackageError(f"{package.name}: apt knows no such package (run apt-get update once)")
    version, deb = fields["Version"], cache / "deb" / Path(fields["Filename"]).name
    if not deb.is_file():
        deb.parent.mkdir(parents=True, exist_ok=True)
        _run(["apt-get", "download", f"{package.name}={version}"], package.name, cwd=deb.parent)
    root = cache / f"{package.name}_{version}"
    if not (root / DONE).is_file():
        shutil.rmtree(root, ignore_errors=True)
        root.mkdir(parents=True)
        members = ["--wildcards", *package.members] if package.members else []
        script = 'deb="$0"; folder="$1"; shift; dpkg-deb --fsys-tarfile "$deb" | tar -x -C "$folder" "$@"'
        _run(["sh", "-c", script, str(deb), str(root), *members], f"{package.name}: unpacking {deb.name}")
        (root / DONE).write_text("")
    return Staged(package, version, root, root, "downloaded")


def _stage_pypi(package: Package, cache: Path) -> Staged:
    try:
        installed = importlib.metadata.distribution(package.name)
    except importlib.metadata.PackageNotFoundError:
        installed = None
    if installed is not None and installed.version == package.version:
        root = Path(installed.locate_file(""))
        unpacked = cache / f"{package.name}_{installed.version}"
        return Staged(package, installed.version, root, unpacked, "installed")
    root = cache / f"{package.name}_{package.version}"
    if not (root / DONE).is_file():
        wheels = cache / "pypi"
        wheel_name = f"{package.name.replace('-', '_')}-{package.version}-*.whl"
        if not list(wheels.glob(wheel_name)):
            wheels.mkdir(parents=True, exist_ok=True)
            _run(
                [
                    "pip",
                    "download",
                    "--no-deps",
                    "--only-binary=:all:",
                    "-d",
                    str(wheels),
                    f"{package.name}=={package.version}",
                ],
                package.name,
            )
        wheel = sorted(wheels.glob(wheel_name))
        if not wheel:
            raise PackageError(f"{package.name}: pip left no wheel matching {wheel_name} in {wheels}")
        shutil.rmtree(root, ignore_errors=True)
        _unzip(wheel[0], root, ())
        (root / DONE).write_text("")
    return Staged(package, str(package.version), root, root, "downloaded")


def _unzip(path: Path, target: Path, members: tuple[str, ...]) -> None:
    """Extract the members of a zip whose names match one of `members` (all when empty)."""
    with zipfile.ZipFile(path) as archive:
        names = [n for n in archive.namelist() if not members or any(fnmatch.fnmatch(n, m) for m in members)]
        target.mkdir(parents=True, exist_ok=True)
        for name in names:
            archive.extract(name, target)  # zipfile keeps every member inside `target`
