"""Where do a checkpoint's joints go wrong: in free generation, or already with the true prefix?

    python studies/joint_errors.py NAME=CKPT [NAME=CKPT ...] [--data data/synth2k] [--split val]
                                   [--shapes 32] [--out results/learning_speed/joint_errors.txt]

For the first `--shapes` shapes of the split (batches of 16, the learning curves' validation
shapes) and every checkpoint (or exported model folder), one table row:
- generated (as validation generates them, seed 0): mean joint count minus the ground truth's,
  mean distance of a generated joint to the nearest ground-truth joint, and the share of
  generated joints farther than 0.1 from every ground-truth joint;
- teacher-forced: from every context Z_k of the ground-truth prefix (k < K), one joint drawn by
  the head, with its mean distance to the nearest joint *still to come* (k..K-1, any of which
  BFS with random sibling order may put next) and the share farther than 0.1; and at the end
  step K, the share of draws within 0.2 of `END_JOINT` (the paper's stop is that mode);
- with a joint pointer, how far the head's offset gets from a point: the mean distance from each
  ground-truth joint to its nearest input point, and from the joint to the head's draw from that
  point (in the teacher-forced context of its step).
Distances are in the model input frame (longest side 1).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from scipy.spatial import cKDTree

from rig_lightning.data import ExampleConfig
from rig_lightning.data.sources import resolve_datasets
from rig_lightning.data.streams import EvalStream
from rig_lightning.model.rig_anything import END_JOINT
from rig_lightning.model_files import load_model
from rig_lightning.training import unpad

FAR = 0.1  # a joint farther than this from its reference counts as misplaced
END_RADIUS = 0.2


@torch.no_grad()
def joint_errors(model, batches: list[dict]) -> dict[str, float]:
    """The row's figures (see the module docstring) over the given batches."""
    count_diff, generated, teacher, end_hits, nearest, offset = [], [], [], [], [], []
    for index, batch in enumerate(batches):
        points, normals = batch["points"], batch["normals"]
        predicted = model.generate(points, normals, generator=torch.Generator().manual_seed(index))
        kmax = int(batch["num_joints"].max())
        shape, out = model.encode(points, normals, batch["joints"][:, :kmax], batch["parents"][:, :kmax])
        steps = kmax + 1
        drawn, _, _ = model.sample_joint(
            out.flatten(0, 1),
            shape.repeat_interleave(steps, 0),
            points.repeat_interleave(steps, 0),
            1.0,
            torch.Generator().manual_seed(index),
        )
        drawn = drawn.view(len(points), steps, 3).numpy()  # (B, kmax + 1, 3): a draw from every Z_k
        for i, skeleton in enumerate(predicted):
            gt = unpad(batch, i)[0].numpy()
            k = len(gt)
            count_diff.append(len(skeleton.joints) - k)
            generated.append(cKDTree(gt).query(skeleton.joints.numpy())[0])
            teacher.append([np.linalg.norm(gt[s:] - drawn[i, s], axis=1).min() for s in range(k)])
            end_hits.append(np.linalg.norm(drawn[i, k] - np.array(END_JOINT)) < END_RADIUS)
            if model.pointer is not None:
                distance, point = cKDTree(points[i].numpy()).query(gt)
                point = torch.from_numpy(point)
                context = model.pointer.conditioned(out[i, :k], shape[i, point])
                head = model.joint_head.sample(context, 1.0, torch.Generator().manual_seed(index))
                nearest.append(distance)
                offset.append(np.linalg.norm(points[i, point].numpy() + head.numpy() - gt, axis=1))
    generated, teacher = np.concatenate(generated), np.concatenate(teacher)
    row = {
        "count - GT": float(np.mean(count_diff)),
        "generated: distance": float(generated.mean()),
        f"generated: share > {FAR}": float((generated > FAR).mean()),
        "teacher-forced: distance": float(teacher.mean()),
        f"teacher-forced: share > {FAR}": float((teacher > FAR).mean()),
        "end sampled at the end": float(np.mean(end_hits)),
    }
    if nearest:
        row["nearest point: distance"] = float(np.concatenate(nearest).mean())
        row["nearest point + offset: distance"] = float(np.concatenate(offset).mean())
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("models", nargs="+", metavar="NAME=CKPT")
    parser.add_argument("--data", default="data/synth2k")
    parser.add_argument("--split", default="val")
    parser.add_argument("--shapes", type=int, default=32)
    parser.add_argument("--out", type=Path, default=None, help="also write the table here")
    args = parser.parse_args()
    if any("=" not in spec for spec in args.models):
        parser.error("give every model as NAME=CKPT")

    rows = {}
    for spec in args.models:
        name, path = spec.split("=", 1)
        model = load_model(path).eval()
        config = ExampleConfig(model.config.num_points, model.config.max_joints)
        stream = EvalStream(args.split, resolve_datasets(args.data, args.split), config, 16, 0)
        batches = []
        for batch in stream:  # the first `shapes` shapes, in the stream's order
            batches.append(
                {
                    k: v[: args.shapes - 16 * len(batches)]
                    for k, v in batch.items()
                    if isinstance(v, torch.Tensor)
                }
            )
            if 16 * len(batches) >= args.shapes:
                break
        rows[name] = joint_errors(model, batches)
        print(name, rows[name], flush=True)

    header = list(dict.fromkeys(key for row in rows.values() for key in row))
    lines = ["| model | " + " | ".join(header) + " |", "|" + "---|" * (len(header) + 1)]
    for name, row in rows.items():  # "-": the figure does not apply (no joint pointer)
        cells = [
            "-" if key not in row else f"{row[key]:+.1f}" if "count" in key else f"{row[key]:.3f}"
            for key in header
        ]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    print("\n".join(lines))
    if args.out:
        args.out.write_text(
            f"shapes: first {args.shapes} of {args.data} ({args.split})\n\n" + "\n".join(lines) + "\n"
        )


if __name__ == "__main__":
    main()
