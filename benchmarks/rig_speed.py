"""Speed of `rig-lightning rig` on one mesh, end to end after start-up, split by stage.

    python benchmarks/rig_speed.py [--model shipped|DIR|X.ckpt] [--preset small] [--vertices 20000]
                                   [--joints 30] [--samples 4] [--skin-points 2048] [--repeats 3]
                                   [--threads N]

The mesh is a UV sphere stretched into an ellipsoid with about `--vertices` vertices, written as
an OBJ. Without `--model` the network is `--preset` with random weights (the diffusion head's
zero-initialised layers replaced by small random ones, so every sampling step does real work)
and `--joints` joints (default 30) are forced with min_joints = max_joints, as a trained model
would stop at a realistic count. With `--model` (`shipped`: the model in the package) the
trained model stops where it decides to, unless `--joints` forces a count. One warm-up run
(imports, first allocations) is not counted; each stage's time is the best of `--repeats` runs.
Stages (as `rigging.rig_file` records them): load (read the file, model frame), generate
(surface sampling and best-of-`samples` generation), skin (vertex normals and weights of every
vertex, or of `--skin-points` samples blended to the vertices), write (GLB, RigNet txt, PNG
preview). Target: under 1 s in all on 2 CPU cores.
"""
from __future__ import annotations

import argparse
import platform
import resource
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
import trimesh
from harness import working_model

from rig_lightning.export import load_model, resolve_model_path
from rig_lightning.rigging import RigOptions, rig_file

STAGES = ("load", "generate", "skin", "write")
TARGET_SECONDS = 1.0


def ellipsoid_obj(path: Path, vertices: int) -> tuple[int, int]:
    """Write a UV-sphere ellipsoid with about `vertices` vertices; return (vertices, faces)."""
    rings = max(3, int(round(np.sqrt(vertices / 4))))  # trimesh gives ~4 rings^2 vertices
    mesh = trimesh.creation.uv_sphere(radius=1.0, count=[rings, 2 * rings])
    mesh.apply_scale([0.4, 1.0, 0.25])
    mesh.export(path)
    return len(mesh.vertices), len(mesh.faces)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default=None, help="shipped, a model folder or a .ckpt (default: random)")
    parser.add_argument("--preset", default="small")
    parser.add_argument("--vertices", type=int, default=20000)
    parser.add_argument("--joints", type=int, default=None, help="joints forced (default: 30 if random)")
    parser.add_argument("--samples", type=int, default=RigOptions.samples)
    parser.add_argument("--skin-points", type=int, default=RigOptions.skin_points)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=torch.get_num_threads())
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    if args.model is None:
        model, described = working_model(args.preset).eval(), f"preset {args.preset} (random weights)"
        args.joints = args.joints or 30
    else:
        path = resolve_model_path(None if args.model == "shipped" else args.model)
        model, described = load_model(path), f"trained model {args.model}"
    limits = {} if args.joints is None else {"max_joints": args.joints, "min_joints": args.joints}
    options = RigOptions(samples=args.samples, skin_points=args.skin_points, **limits)
    with tempfile.TemporaryDirectory() as folder, torch.inference_mode():
        mesh = Path(folder) / "ellipsoid.obj"
        num_vertices, num_faces = ellipsoid_obj(mesh, args.vertices)
        rig_file(model, mesh, Path(folder), "warmup", options)
        runs, cpu, joints = [], [], set()
        for _ in range(args.repeats):
            start = time.process_time()
            entry = rig_file(model, mesh, Path(folder), "mesh", options)
            cpu.append(time.process_time() - start)
            runs.append(entry["stage_seconds"])
            joints.add(entry["joints"])
    best = {stage: min(run[stage] for run in runs) for stage in STAGES}
    total = sum(best.values())

    print(f"machine: {platform.processor() or platform.machine()}, {torch.get_num_threads()} threads, "
          f"torch {torch.__version__}")
    forced = "forced" if args.joints else "generated"
    print(f"{described}, {num_vertices} vertices, {num_faces} faces, "
          f"{'/'.join(map(str, sorted(joints)))} joints {forced}, best of {args.samples} samples, "
          f"{f'{args.skin_points} skin points' if args.skin_points else 'every vertex skinned by the network'}, "
          f"best of {args.repeats} runs")
    print(f"| {'stage':<10} | {'seconds':>8} | {'share':>6} |")
    print(f"|{'-' * 12}|{'-' * 10}|{'-' * 8}|")
    for stage in STAGES:
        print(f"| {stage:<10} | {best[stage]:8.3f} | {best[stage] / total:6.1%} |")
    print(f"| {'total':<10} | {total:8.3f} | {1:6.0%} |")
    print(f"CPU time of a whole run (all threads, best): {min(cpu):.3f} s; on a busy machine this, "
          "not the wall time, is what one thread would take alone")
    print(f"total / target ({TARGET_SECONDS:.0f} s) = {total / TARGET_SECONDS:.2f} "
          f"({'met' if total <= TARGET_SECONDS else 'MISSED'})")
    print(f"peak resident memory: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MiB")


if __name__ == "__main__":
    main()
