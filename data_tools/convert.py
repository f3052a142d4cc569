"""`rig-data convert`: real rigged files to training shards, with a report of every asset.

Inputs are files or folders (searched recursively) holding single-file rigged meshes of any format
in the reader registry (`rig_lightning.io.readers.FORMATS`: glTF/GLB, ...) and RigNet pairs
(`obj/<id>.obj` + `rig_info/<id>.txt`, likewise `obj_remesh/` + `rig_info_remesh/`, or `<id>.obj`
beside `<id>_rig.txt`). Each asset is read (`rig_lightning.io`), checked against the paper's filter
rules (`FilterRules`), moved to the metric frame, given per-joint feature sizes, and written with
`DatasetWriter`. `OUT/report.json` lists every input found, kept or dropped, with the reason;
each drop is also printed to stderr. The rules and the report format are in docs/converting.md.
"""

from __future__ import annotations

import json
import re
import sys
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import trimesh
from tqdm import tqdm

from rig_lightning.io.mesh import RENORMALIZE_TOLERANCE, RigFileError, RiggedMesh
from rig_lightning.io.readers import FORMATS, format_of, read_rigged
from rig_lightning.io.rignet import read_rignet
from rig_lightning.io.shards import Asset, DatasetWriter
from rig_lightning.metrics.functional import feature_size
from rig_lightning.rig import MAX_JOINTS, Frame, Rig, RigError

SIDECAR_SUFFIX = ".meta.json"  # `<name>.meta.json` beside an asset's main file: category, license, source


@dataclass(frozen=True)
class FilterRules:
    """The paper's data filter (Dataset section), with our thresholds. Lengths are in the metric
    frame (longest side of the mesh's bounding box = 1)."""

    max_joints: int = MAX_JOINTS  # "more than 64 joints are excluded"
    min_vertices: int = 100  # "overly simplified shapes (very few vertices and faces)"
    min_faces: int = 100
    # "skeletons that do not align with the geometry": a joint may lie at most this far outside
    # the surface (tips of fingers, tails and ears often sit on or just past it).
    outside_tolerance: float = 0.05
    # weight rows off 1 by at most this are renormalised (and noted); further off drops the asset
    renormalize_tolerance: float = RENORMALIZE_TOLERANCE


@dataclass
class Candidate:
    """One asset found among the inputs: a file of a registered format or a RigNet obj with its
    rig file."""

    path: Path  # the rigged file, or the RigNet obj
    source: str  # path relative to the input it was found under
    rig_path: Path | None = None  # RigNet rig_info / _rig.txt
    problem: str | None = None  # found, but cannot be converted (e.g. an obj without rig file)
    format: str = field(init=False)  # a `readers.Format` name, "rignet", or "unknown"

    def __post_init__(self):
        fmt = format_of(self.path)
        rignet = self.path.suffix.lower() in (".obj", ".txt")
        self.format = fmt.name if fmt else "rignet" if rignet else "unknown"


# ---------------------------------------------------------------------------------------------
# Finding inputs


def rig_file_of(obj: Path) -> Path | None:
    """The RigNet rig file of an obj: `<id>_rig.txt` beside it, or `rig_info<S>/<id>.txt` beside
    its folder `obj<S>/` (RigNet's layout, S = '' or '_remesh')."""
    beside = obj.with_name(f"{obj.stem}_rig.txt")
    if beside.is_file():
        return beside
    folder = obj.parent
    if _is_layout_folder(folder.name, "obj"):
        dataset = folder.parent / f"rig_info{folder.name[3:]}" / f"{obj.stem}.txt"
        if dataset.is_file():
            return dataset
    return None


def obj_of(rig_file: Path) -> Path | None:
    """The obj a RigNet rig file belongs to (the inverse of `rig_file_of`), or None."""
    if rig_file.name.endswith("_rig.txt"):
        obj = rig_file.with_name(rig_file.name[: -len("_rig.txt")] + ".obj")
    elif _is_layout_folder(rig_file.parent.name, "rig_info"):
        obj = rig_file.parent.parent / f"obj{rig_file.parent.name[8:]}" / f"{rig_file.stem}.obj"
    else:
        return None
    return obj if obj.is_file() and rig_file_of(obj) == rig_file else None


def _is_layout_folder(name: str, kind: str) -> bool:
    """`obj`, `obj_remesh`, ... (kind "obj") or `rig_info`, `rig_info_remesh`, ... (kind "rig_info")."""
    return name == kind or name.startswith(kind + "_")


def _is_rig_file(path: Path) -> bool:
    return path.suffix == ".txt" and (
        path.name.endswith("_rig.txt") or _is_layout_folder(path.parent.name, "rig_info")
    )


def _relative(path: Path, base: Path) -> str:
    return path.relative_to(base).as_posix() if path.is_relative_to(base) else path.name


def find_inputs(inputs: list[Path]) -> list[Candidate]:
    """Every asset among `inputs` (files, or folders searched recursively), each once.

    Files that cannot form an asset are returned with `problem` set: an obj without a rig file,
    a rig file without its obj, an explicitly named file of another type, a missing path.
    """
    found: dict[Path, Candidate] = {}

    def add(candidate: Candidate) -> None:
        found.setdefault(candidate.path.resolve(), candidate)

    for given in map(Path, inputs):
        if given.is_dir():
            base, files = given, sorted(p for p in given.rglob("*") if p.is_file())
        elif given.is_file():
            base, files = given.parent, [given]
        else:
            add(Candidate(given, given.name, problem="no such file or folder"))
            continue
        for path in files:
            source, suffix = _relative(path, base), path.suffix.lower()
            if format_of(path) is not None:
                add(Candidate(path, source))
            elif suffix == ".obj":
                rig = rig_file_of(path)
                problem = (
                    None
                    if rig
                    else (
                        f"no rig file: expected {path.stem}_rig.txt beside it or "
                        f"rig_info/{path.stem}.txt beside its obj/ folder"
                    )
                )
                add(Candidate(path, source, rig, problem))
            elif _is_rig_file(path):
                obj = obj_of(path)
                if obj is None:
                    add(Candidate(path, source, path, "a rig file without its obj"))
                else:
                    add(Candidate(obj, _relative(obj, base), path))
            elif not given.is_dir():
                add(Candidate(path, source, problem=f"unknown format {suffix!r} ({known_formats()})"))
    return sorted(found.values(), key=lambda c: str(c.path))


def known_formats() -> str:
    """The inputs `convert` reads, for messages: every registered suffix and the RigNet pair."""
    suffixes = ", ".join(suffix for fmt in FORMATS for suffix in fmt.suffixes)
    return f"reads {suffixes}, and .obj with a RigNet rig file"


# ---------------------------------------------------------------------------------------------
# Rules


def joints_outside(vertices: np.ndarray, faces: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """How far each joint lies outside the mesh (0 inside).

    Real meshes are often several pieces that overlap (a body, eyes, clothes), and a point
    inside two closed pieces crosses an even number of surfaces on its way out, so inside is
    decided per connected piece (after merging duplicate vertices, so seams do not open it): a
    joint is inside when it is inside any piece, by `trimesh.contains` for a watertight piece,
    else by a majority vote of ray parity over 5 fixed directions (`contains` is unreliable on
    open meshes). The distance is to the nearest point of the whole mesh."""
    mesh = trimesh.Trimesh(vertices, faces, process=True)
    distance = trimesh.proximity.closest_point(mesh, joints)[1]
    inside = np.zeros(len(joints), bool)
    for piece in mesh.split(only_watertight=False):
        low, high = piece.bounds
        candidates = np.flatnonzero(~inside & np.all((joints >= low) & (joints <= high), axis=1))
        if len(candidates) and piece.is_watertight:
            inside[candidates] = piece.contains(joints[candidates])
        elif len(candidates):
            inside[candidates] = _parity_inside(piece, joints[candidates])
    return np.where(inside, 0.0, distance)


def _parity_inside(mesh: trimesh.Trimesh, points: np.ndarray) -> np.ndarray:
    """Inside an open mesh: most of 5 rays from the point cross its surface an odd number of times."""
    directions = np.array(
        [
            [0.48, 0.6, 0.64],
            [-0.6, 0.64, -0.48],
            [0.64, -0.48, -0.6],
            [-0.36, -0.48, 0.8],
            [0.8, 0.36, -0.48],
        ]
    )
    votes = np.zeros(len(points), np.int64)
    for direction in directions:
        rays = np.tile(direction, (len(points), 1))
        _, ray = mesh.ray.intersects_id(points, rays, multiple_hits=True)
        votes += np.bincount(ray, minlength=len(points)) % 2
    return votes * 2 > len(directions)


def broken_rule(mesh: RiggedMesh, outside: np.ndarray, rules: FilterRules) -> str | None:
    """The first filter rule the asset breaks (as a sentence), or None. The rig is already a
    valid tree (the readers validate it); `outside` is `joints_outside` in the metric frame."""
    rig = mesh.rig
    if rig.num_joints > rules.max_joints:
        return f"{rig.num_joints} joints, more than the limit of {rules.max_joints}"
    if len(mesh.vertices) < rules.min_vertices or len(mesh.faces) < rules.min_faces:
        return (
            f"too simple: {len(mesh.vertices)} vertices and {len(mesh.faces)} faces "
            f"(the minimum is {rules.min_vertices} and {rules.min_faces})"
        )
    worst = int(outside.argmax())
    if outside[worst] > rules.outside_tolerance:
        count = int((outside > rules.outside_tolerance).sum())
        return (
            f"skeleton not aligned with the mesh: joint {rig.names[worst]!r} lies {outside[worst]:.3f} "
            f"outside it ({count} joints beyond the tolerance {rules.outside_tolerance}, metric frame)"
        )
    return None


def prune_ground_root(rig: Rig, outside: np.ndarray, tolerance: float) -> tuple[Rig, np.ndarray, str | None]:
    """Game rigs often stand on a root bone at the feet, outside the mesh, with no skin weight and
    the hips as its one child; it would fail the alignment rule though it moves nothing. Such
    roots are pruned (repeatedly) and the child becomes the root. Returns the rig, the `outside`
    of its joints, and the note (None when nothing was pruned)."""
    parents, weighted = np.asarray(rig.parents), rig.weights.sum(0) > 0
    root, pruned = int(np.flatnonzero(parents < 0)[0]), []
    while True:
        children = np.flatnonzero(parents == root)
        if len(children) != 1 or weighted[root] or outside[root] <= tolerance:
            break
        pruned.append(root)
        root = int(children[0])
    if not pruned:
        return rig, outside, None
    keep = np.setdiff1d(np.arange(rig.num_joints), pruned)
    parents = parents.copy()
    parents[root] = -1  # pruned joints are referenced by nothing kept
    repaired = Rig(rig.joints, parents, rig.names, rig.weights).reordered(keep)
    names = ", ".join(f"{rig.names[k]!r} ({outside[k]:.3f} outside)" for k in pruned)
    note = (
        f"pruned the root {names}: no skin weight, outside the mesh (metric frame), one child; "
        f"{rig.names[root]!r} is the root"
    )
    return repaired, outside[keep], note


# ---------------------------------------------------------------------------------------------
# Converting


def _sidecar(path: Path) -> dict:
    """`category`, `license` and `source` from `<name>.meta.json` beside `path`, if present."""
    file = path.with_name(path.stem + SIDECAR_SUFFIX)
    if not file.is_file():
        return {}
    try:
        meta = json.loads(file.read_text())
    except (OSError, ValueError) as error:
        raise RigFileError(file, None, f"not a readable JSON sidecar ({error})") from None
    if not isinstance(meta, dict):
        raise RigFileError(file, None, "a sidecar must hold a JSON object")
    return {key: str(meta[key]) for key in ("category", "license", "source") if key in meta}


def _load(candidate: Candidate, rules: FilterRules) -> RiggedMesh:
    if candidate.format != "rignet":
        return read_rigged(candidate.path, rules.renormalize_tolerance)
    return read_rignet(candidate.path, candidate.rig_path, renormalize_tolerance=rules.renormalize_tolerance)


def _unique_key(path: Path, taken: set[str]) -> str:
    """A dot-free WebDataset key from the file name, with `_2`, `_3`, ... if already taken."""
    stem = re.sub(r"[^A-Za-z0-9_-]+", "_", path.stem).strip("_") or "asset"
    key, n = stem, 1
    while key in taken:
        n += 1
        key = f"{stem}_{n}"
    taken.add(key)
    return key


def _reason(error: RigFileError | RigError, candidate: Candidate) -> str:
    """The error without the file name when the file is the candidate's own (the report names it)."""
    if isinstance(error, RigFileError) and error.path == str(candidate.path):
        return error.reason if error.line is None else f"line {error.line}: {error.reason}"
    return str(error)


def convert_one(candidate: Candidate, rules: FilterRules) -> tuple[Asset | None, dict]:
    """The asset of one candidate (None if dropped; its key is left for the caller to set) and
    its report entry."""
    entry: dict = {"input": str(candidate.path), "source": candidate.source, "format": candidate.format}
    if candidate.rig_path is not None:
        entry["rig_file"] = str(candidate.rig_path)
    if candidate.problem:
        return None, {**entry, "status": "dropped", "reason": candidate.problem}
    try:
        mesh = _load(candidate, rules)
        meta = _sidecar(candidate.path)
        frame = Frame.of(mesh.vertices)
    except (RigFileError, RigError) as error:
        return None, {**entry, "status": "dropped", "reason": _reason(error, candidate)}
    vertices = frame.to_unit(mesh.vertices)
    outside = joints_outside(vertices, mesh.faces, frame.to_unit(mesh.rig.joints))
    rig, outside, note = prune_ground_root(mesh.rig, outside, rules.outside_tolerance)
    mesh = RiggedMesh(mesh.vertices, mesh.faces, rig, mesh.notes + ([note] if note else []))
    entry.update(
        num_joints=rig.num_joints,
        num_vertices=len(mesh.vertices),
        num_faces=len(mesh.faces),
        notes=mesh.notes,
    )
    reason = broken_rule(mesh, outside, rules)
    if reason:
        return None, {**entry, "status": "dropped", "reason": reason}
    joints = frame.to_unit(rig.joints)
    asset = Asset(
        key="",
        vertices=vertices,
        faces=mesh.faces,
        rig=Rig(joints, rig.parents, rig.names, rig.weights),
        category=meta.get("category", "unknown"),
        source=meta.get("source", candidate.source),
        license=meta.get("license", "unknown"),
        feature_size=np.asarray(feature_size(vertices, mesh.faces, joints, rig.parents), np.float32),
        extra={"original_center": [float(x) for x in frame.center], "original_scale": float(frame.scale)},
    )
    return asset, {**entry, "status": "kept"}


def run_convert(
    inputs: list[Path], out: Path, shard_size: int = 256, *, rules: FilterRules | None = None
) -> dict:
    """Convert every asset found in `inputs` into shards under `out`; return the report that is
    also written to `out/report.json`. Bad files are dropped and reported, never raised."""
    rules = rules or FilterRules()
    out = Path(out)
    entries, taken = [], set()
    with DatasetWriter(out, shard_size=shard_size) as writer:
        candidates = find_inputs([Path(p) for p in inputs])
        # on stderr, and only on a terminal (disable=None): logs and pipes get the drop lines alone
        progress = tqdm(candidates, desc="convert", unit="asset", file=sys.stderr, disable=None)
        for candidate in progress:
            try:
                asset, entry = convert_one(candidate, rules)
            except Exception as error:  # a bug, not bad input: show it, report it, convert the rest
                tqdm.write(traceback.format_exc(), file=sys.stderr, end="")
                asset, entry = (
                    None,
                    {
                        "input": str(candidate.path),
                        "source": candidate.source,
                        "format": candidate.format,
                        "status": "dropped",
                        "reason": f"internal error (a bug): {type(error).__name__}: {error}",
                    },
                )
            if asset is None:
                tqdm.write(f"{entry['input']}: {entry['reason']}", file=sys.stderr)  # above the bar
            else:
                asset.key = _unique_key(candidate.path, taken)
                entry.update(key=asset.key, split=writer.write(asset))
            entries.append(entry)
    kept = sum(entry["status"] == "kept" for entry in entries)
    report = {
        "inputs": [str(p) for p in inputs],
        "num_found": len(entries),
        "num_kept": kept,
        "num_dropped": len(entries) - kept,
        "splits": dict(writer.counts),
        "rules": asdict(rules),
        "assets": entries,
    }
    (out / "report.json").write_text(json.dumps(report, indent=2))
    return report
