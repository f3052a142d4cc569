"""OpenClonk's C4Group archives (`.ocd`, `.ocf`, `.ocg`, ...), unpacked to folders.

A packed group is gzip data whose first two bytes are changed (1E 8C instead of 1F 8B). Inside:
a 204-byte header, scrambled (every byte XOR 0xED, then the first and third byte of every group
of three swapped), starting `RedWolf Design GrpFolder` with the entry count at byte 36; then one
316-byte entry per file (name: 260 bytes, NUL-padded; then int32 packed flag, child-group flag,
size, a reserved field, and offset from the end of the entry table); then the data. An entry
that is a child group holds another group, unpacked the same way into a subfolder.
"""

from __future__ import annotations

import gzip
import struct
import zlib
from pathlib import Path, PurePosixPath

HEADER_SIZE, ENTRY_SIZE = 204, 316
HEADER_ID = b"RedWolf Design GrpFolder"


class GroupError(ValueError):
    """A file that is not a readable C4Group; the message names it."""


def unpack_group(path: str | Path, out: str | Path, keep: tuple[str, ...] = ()) -> list[Path]:
    """Write the files of the group `path` (and of its child groups, as subfolders) under `out`;
    only names ending in one of `keep` (lower case) when given. Returns the files written."""
    path, out = Path(path), Path(out)
    written: list[Path] = []
    _unpack(path, path.read_bytes(), out, keep, written)
    return written


def _unpack(path: Path, data: bytes, out: Path, keep: tuple[str, ...], written: list[Path]) -> None:
    if data[:2] == b"\x1e\x8c":
        try:
            data = gzip.decompress(b"\x1f\x8b" + data[2:])
        except (OSError, EOFError, zlib.error) as error:
            raise GroupError(f"{path}: not a readable packed C4Group ({error})") from None
    if len(data) < HEADER_SIZE:
        raise GroupError(f"{path}: too short for a C4Group header")
    header = _unscramble(data[:HEADER_SIZE])
    if not header.startswith(HEADER_ID):
        raise GroupError(f"{path}: not a C4Group (no {HEADER_ID.decode()!r} header)")
    (count,) = struct.unpack_from("<i", header, 36)
    base = HEADER_SIZE + ENTRY_SIZE * count
    if count < 0 or base > len(data):
        raise GroupError(f"{path}: the header lists {count} entries, more than the file holds")
    for k in range(count):
        entry = data[HEADER_SIZE + ENTRY_SIZE * k : HEADER_SIZE + ENTRY_SIZE * (k + 1)]
        name = entry[:260].split(b"\0")[0].decode("latin-1")
        _, child, size, _, offset = struct.unpack_from("<5i", entry, 260)
        if not name or PurePosixPath(name).name != name or name in (".", ".."):
            raise GroupError(f"{path}: entry {k} has the unsafe name {name!r}")
        if offset < 0 or size < 0 or base + offset + size > len(data):
            raise GroupError(f"{path}: entry {name!r} lies past the end of the group")
        blob = data[base + offset : base + offset + size]
        if child:
            _unpack(path / name, blob, out / name, keep, written)
        elif not keep or name.lower().endswith(keep):
            (out / name).parent.mkdir(parents=True, exist_ok=True)
            (out / name).write_bytes(blob)
            written.append(out / name)


def _unscramble(header: bytes) -> bytes:
    data = bytearray(byte ^ 0xED for byte in header)
    for i in range(0, len(data) - 2, 3):
        data[i], data[i + 2] = data[i + 2], data[i]
    return bytes(data)
