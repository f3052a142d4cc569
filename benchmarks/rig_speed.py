"""Speed of `rig-lightning rig` on one 20,000-vertex creature: the Python path the command runs per
mesh, by stage, and the command end to end.

    python benchmarks/rig_speed.py [--model shipped|DIR|X.ckpt] [--vertices 20000] [--repeats 3]
                                   [--joints N] [--skin-points 2048] [--threads N] [--no-cli]

The mesh is a procedural humanoid (`rig-data synth`'s generator, seed 0), subdivided (each
triangle into four, the new vertices on the edges' midpoints) to `--vertices` vertices: whole
while it stays under the count, then only as many of its first faces as reach it; written as an
OBJ. Two rows, each the best of `--repeats` runs after one warm-up run:

- Python: `rig_command.rig_file`, what `rig` does for each mesh once the model is loaded (load the
  file, generate the best of the model's skeleton count, skin, write GLB, RigNet txt and PNG),
  with the settings `rig` takes by default (the model's generation settings); its stages
  are the best of each over the runs;
- CLI: `rig-lightning rig MESH --out DIR --model M` as a child process, end to end: the
  interpreter's start, the imports and the model's loading come on top of the same work.

The model stops where it decides to unless `--joints` forces a count. Target: under 1 s for the
Python path on 2 CPU cores (one mesh rigged interactively, as a Blender add-on would call it);
the ratio is printed for both rows. `--model` defaults to the model shipped in the package; a
network with random weights cannot stand in (it does not stop at a realistic count).
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
import trimesh
from harness import load_average, machine

from data_tools.synth.generate import generate_asset
from rig_lightning.inference import RigOptions
from rig_lightning.model_files import generation_of, load_model, resolve_model_path
from rig_lightning.rig_command import rig_file

STAGES = ("load", "generate", "skin", "write")
TARGET_SECONDS = 1.0


def creature_obj(path: Path, vertices: int) -> tuple[int, int]:
    """Write a procedural humanoid of `vertices` vertices (at least the generator's own count):
    subdivided whole while that stays under `vertices`, then its first faces subdivided, as many
    as bring it to that count (their last may pass it by up to 2); (vertices, faces)."""
    asset = generate_asset(0, 0, "humanoid")
    mesh = trimesh.Trimesh(asset.vertices, asset.faces, process=False)
    while len(mesh.subdivide().vertices) <= vertices:
        mesh = mesh.subdivide()
    low, high = 0, len(mesh.faces)  # the fewest first faces whose subdivision reaches `vertices`
    while low < high and len(mesh.vertices) < vertices:
        middle = (low + high) // 2
        if len(mesh.subdivide(face_index=np.arange(middle)).vertices) >= vertices:
            high = middle
        else:
            low = middle + 1
    if low:
        mesh = mesh.subdivide(face_index=np.arange(low))
    mesh.export(path)
    return len(mesh.vertices), len(mesh.faces)


def python_runs(model, mesh: Path, folder: Path, options: RigOptions, repeats: int) -> list[dict]:
    """`repeats` summary entries of `rig_file` on `mesh`, after one warm-up run."""
    with torch.inference_mode():
        rig_file(model, mesh, folder, "warmup", options)
        return [rig_file(model, mesh, folder, "mesh", options) for _ in range(repeats)]


def cli_seconds(mesh: Path, folder: Path, model: Path, options: RigOptions, repeats: int) -> float | str:
    """Best wall seconds of `rig-lightning rig` on `mesh` as a child process, after one warm-up;
    the command's last line on stderr when it fails."""
    command = [
        sys.executable,
        "-m",
        "rig_lightning",
        "rig",
        str(mesh),
        "--out",
        str(folder / "cli"),
        "--model",
        str(model),
        f"--skin_points={options.skin_points}",
        f"--max_joints={options.max_joints}",
        f"--min_joints={options.min_joints}",
    ]
    env = os.environ | {"OMP_NUM_THREADS": str(torch.get_num_threads())}
    best = float("inf")
    for run in range(repeats + 1):
        start = time.perf_counter()
        done = subprocess.run(command, env=env, capture_output=True, text=True, check=False)
        if done.returncode:
            return (done.stderr.strip().splitlines() or [f"exit code {done.returncode}"])[-1]
        if run:  # the first run warms the file cache
            best = min(best, time.perf_counter() - start)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="shipped", help="shipped, a model folder or a .ckpt")
    parser.add_argument("--vertices", type=int, default=20000)
    parser.add_argument(
        "--joints", type=int, default=None, help="joints forced (default: where the model stops)"
    )
    parser.add_argument("--skin-points", type=int, default=RigOptions.skin_points)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=torch.get_num_threads())
    parser.add_argument("--no-cli", action="store_true", help="time the Python path only")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    path = resolve_model_path(None if args.model == "shipped" else args.model)
    model = load_model(path)
    generation = generation_of(model).overridden(None, None, None, RigOptions.samples)  # as `rig` defaults
    limit = model.config.max_joints if args.joints is None else args.joints
    options = RigOptions(
        samples=generation.num_samples,
        temperature=generation.temperature,
        pointer_temperature=generation.pointer_temperature,
        max_joints=limit,
        min_joints=0 if args.joints is None else args.joints,
        skin_points=args.skin_points,
    )
    with tempfile.TemporaryDirectory() as folder:
        mesh = Path(folder) / "creature.obj"
        num_vertices, num_faces = creature_obj(mesh, args.vertices)
        runs = python_runs(model, mesh, Path(folder), options, args.repeats)
        cli = None if args.no_cli else cli_seconds(mesh, Path(folder), path, options, args.repeats)
    best = {stage: min(run["stage_seconds"][stage] for run in runs) for stage in STAGES}
    total = min(run["seconds"] for run in runs)

    print(f"machine: {machine()}")
    joints = "/".join(map(str, sorted({run["joints"] for run in runs})))
    print(
        f"model {args.model} ({path}), procedural humanoid of {num_vertices} vertices and {num_faces} faces, "
        f"{joints} joints {'forced' if args.joints else 'generated'}, best of {options.samples} skeletons, "
        f"temperature {options.temperature}, {options.skin_points or 'every vertex as'} skin points, "
        f"best of {args.repeats} runs"
    )
    print(f"| {'stage (Python path)':<22} | {'seconds':>8} |")
    print(f"|{'-' * 24}|{'-' * 10}|")
    for stage in STAGES:
        print(f"| {stage:<22} | {best[stage]:8.3f} |")
    print()
    print(f"| {'row':<50} | {'seconds':>8} | {'/ target':>8} |")
    print(f"|{'-' * 52}|{'-' * 10}|{'-' * 10}|")
    rows = [("Python: rig_command.rig_file (model loaded once)", total)]
    if isinstance(cli, float):
        rows.append(("CLI: rig-lightning rig, end to end (a new process)", cli))
    for name, seconds in rows:
        print(f"| {name:<50} | {seconds:8.3f} | {seconds / TARGET_SECONDS:8.2f} |")
    if isinstance(cli, str):
        print(f"CLI: rig-lightning rig failed: {cli}")
    verdict = "met" if total <= TARGET_SECONDS else "MISSED"
    print(f"target: the Python path under {TARGET_SECONDS:.0f} s: {verdict}")
    print(
        f"peak resident memory of this process: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB"
    )
    print(load_average())


if __name__ == "__main__":
    main()
