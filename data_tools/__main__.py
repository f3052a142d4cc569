"""`rig-data`: make and inspect training shards (synth, convert, packages, stats, pose)."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path


def synth(out: Path, num: int, seed: int, shard_size: int = 256, workers: int = 2) -> int:
    """Procedural rigged assets as WebDataset shards with a train/val/test split."""
    from data_tools.synth import run_synth

    index = run_synth(out, num=num, seed=seed, shard_size=shard_size, workers=workers)
    counts = {split: info["num_samples"] for split, info in index["splits"].items()}
    print(f"wrote {sum(counts.values())} assets to {out} ({counts})")
    return 0


def convert(inputs: list[Path], out: Path, shard_size: int = 256) -> int:
    """Real rigged files (glTF/GLB, RigNet obj + rig_info) to shards, with a report."""
    from data_tools.convert import run_convert

    report = run_convert(inputs, out, shard_size=shard_size)
    kept = sum(1 for entry in report["assets"] if entry["status"] == "kept")
    print(f"kept {kept} of {len(report['assets'])} assets; report: {out / 'report.json'}")
    return 0 if kept or not report["assets"] else 1


def packages(
    out: Path, cache: Path, package: list[str] | None = None, shard_size: int = 256, list_only: bool = False
) -> int:
    """Rigged assets of registry packages (0 A.D., SuperTuxKart, ...) as shards split by package,
    with manifest.json (package, version, file, sha256, licence, category, joints, why dropped)."""
    from data_tools.real import PACKAGES, package_named, run_packages

    if list_only:
        for entry in PACKAGES:
            print(f"{entry.name:20} {entry.registry:5} {entry.split:6} {entry.licence}")
        return 0
    try:
        chosen = [package_named(name) for name in package] if package else PACKAGES
    except KeyError as error:
        print(error.args[0], file=sys.stderr)
        return 2
    manifest = run_packages(out, cache, chosen, shard_size=shard_size)
    kept = sum(entry["status"] == "kept" for entry in manifest["assets"])
    found = len(manifest["assets"])
    print(f"kept {kept} of {found} files {manifest['splits']}; manifest: {out / 'manifest.json'}")
    return 0 if kept or not manifest["assets"] else 1


def stats(shards: str, out: Path) -> int:
    """stats.json, a category bar chart and a joint-count histogram for a set of shards."""
    from data_tools.stats import run_stats

    result = run_stats(shards, out)
    print(json.dumps({k: result[k] for k in ("num_samples", "categories", "joints")}, indent=2))
    for problem in result["broken"]:
        print(f"skipped: {problem}", file=sys.stderr)
    return 0


def pose(source: Path, out: Path, seed: int = 0, max_angle: float = 45.0) -> int:
    """A posed copy of a dataset folder (the paper's pose augmentation on the mesh vertices),
    for scoring on posed shapes; same splits and shard size."""
    from data_tools.pose import PoseError, run_pose

    try:
        result = run_pose(source, out, seed=seed, max_angle=max_angle)
    except PoseError as error:
        print(error, file=sys.stderr)
        return 2
    print(f"posed {result['num_posed']} of {result['num_listed']} samples into {out} ({result['splits']})")
    if result["skipped"]:
        print(f"skipped {len(result['skipped'])} broken (named above)", file=sys.stderr)
    return 0 if result["num_posed"] else 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rig-data", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)

    command = commands.add_parser("synth", help=synth.__doc__)
    command.add_argument("--out", type=Path, required=True)
    command.add_argument("--num", type=int, required=True)
    command.add_argument("--seed", type=int, default=0)
    command.add_argument("--shard-size", dest="shard_size", type=int, default=256)
    command.add_argument("--workers", type=int, default=2)
    command.set_defaults(run=synth)

    command = commands.add_parser("convert", help=convert.__doc__)
    command.add_argument("inputs", type=Path, nargs="+", metavar="INPUT")
    command.add_argument("--out", type=Path, required=True)
    command.add_argument("--shard-size", dest="shard_size", type=int, default=256)
    command.set_defaults(run=convert)

    command = commands.add_parser("packages", help=packages.__doc__)
    command.add_argument("--out", type=Path, default=Path("data/real"))
    command.add_argument(
        "--cache",
        type=Path,
        default=Path.home() / ".cache" / "rig_lightning" / "packages",
        help="downloads and unpacked packages, reused by later runs",
    )
    command.add_argument("--package", action="append", metavar="NAME", help="only this package (repeatable)")
    command.add_argument("--shard-size", dest="shard_size", type=int, default=256)
    command.add_argument("--list", dest="list_only", action="store_true", help="list the catalogue and exit")
    command.set_defaults(run=packages)

    command = commands.add_parser("stats", help=stats.__doc__)
    command.add_argument("shards", metavar="SHARDS", help="a WebDataset URL: path, brace pattern or pipe:")
    command.add_argument("--out", type=Path, required=True)
    command.set_defaults(run=stats)

    command = commands.add_parser("pose", help=pose.__doc__)
    command.add_argument("source", type=Path, metavar="IN", help="a dataset folder with index.json")
    command.add_argument("--out", type=Path, required=True)
    command.add_argument("--seed", type=int, default=0)
    command.add_argument(
        "--max-angle", dest="max_angle", type=float, default=45.0, help="degrees per joint (the paper's 45)"
    )
    command.set_defaults(run=pose)
    return parser


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(message)s")
    args = vars(build_parser().parse_args(argv))
    args.pop("command")
    return args.pop("run")(**args)


if __name__ == "__main__":
    sys.exit(main())
