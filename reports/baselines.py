"""The baselines of the results report, scored on one set of shards as `rig-lightning evaluate`
scores a model: the same examples (its evaluation stream, same seed) and the same metric classes
(`rig_lightning.metrics`, docs/metrics.md).

- Skeleton, random surface points: as many of the shape's input points as it has GT joints
  (`metrics.functional.random_surface_joints`, the "learned nothing" level that training logs as
  random_cd_j2j), joined by a random tree: each joint's parent drawn uniformly among the joints
  before it, the first the root.
- Connectivity, random tree: the same random tree over the GT joints (in their BFS order, rooted at
  the GT root); minimum spanning tree: the tree of least total bone length over the GT joints,
  rooted at the GT root, a rule that needs no learning.
- Skinning, nearest bone: every vertex wholly to the joint that moves its nearest bone (a joint
  moves the bones to its children; a leaf stands for itself as a point), by Euclidean distance to
  the bone segments. The synthetic generator (`data_tools.synth.skinning`) blends its ground truth
  from these distances softly, over every bone about as near as the nearest (its temperature is a
  third of the limb's radius), so no one-hot rule scores well there. On 2 shapes per synthetic
  category (`skin_baseline_check.py`'s default run) the one-hot of the GT's own heaviest joint
  scores skin avg L1 0.81 (the largest GT weight averages 0.60; 0.37 on serpents, 1 on the rigid
  articulated objects) and nearest bone 0.95. Nearest bone picks that heaviest joint on 81% of the
  vertices, a child of it on 14% (near a joint, where the GT splits almost evenly) and, on 5%, an
  end-marker leaf (a head's tip) that the generator never weights.
- Skinning, Blender's automatic weights (bone heat, `bone_heat.py`), given the GT skeleton: needs
  an interpreter with `bpy`; its unweighted vertices are scored as zero rows and counted.
"""

from __future__ import annotations

import numpy as np
import torch
from bone_heat import bone_heat_weights
from scipy.sparse.csgraph import breadth_first_order, minimum_spanning_tree
from scipy.spatial.distance import cdist

from data_tools.synth.skinning import bone_distances
from rig_lightning.data import EvalStream, ExampleConfig, resolve_datasets
from rig_lightning.metrics import ConnectivityMetrics, SkeletonMetrics, SkinningMetrics
from rig_lightning.metrics import functional as F
from rig_lightning.training import unpad

BATCH_SIZE = 8  # shapes per batch of the evaluation stream, as `evaluate`'s default


def nearest_bone_weights(vertices: np.ndarray, joints: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """One-hot weights (V, K): each vertex to the joint moving its nearest bone (or leaf point).

    Past the tip of a limb a vertex is as near the leaf's point as the end of the leaf's bone;
    such ties go to the higher joint index, the leaf (parents precede children), as a Blender
    leaf bone, which extends past its joint, would take them.
    """
    distances = bone_distances(vertices, joints, parents, owners=range(len(joints)))  # (V, K)
    last_nearest = distances.shape[1] - 1 - distances[:, ::-1].argmin(1)
    weights = np.zeros(distances.shape, np.float32)
    weights[np.arange(len(vertices)), last_nearest] = 1
    return weights


def random_tree_parents(count: int, rng: np.random.Generator) -> np.ndarray:
    """Parents (count,) of a random tree in BFS-like order: joint 0 the root, joint k > 0 a child
    of a joint drawn uniformly from 0..k-1."""
    return np.array([-1] + [int(rng.integers(k)) for k in range(1, count)], np.int64)


def spanning_tree_parents(joints: np.ndarray, root: int) -> np.ndarray:
    """Parents (K,) of the minimum spanning tree over the joints' distances, rooted at `root`."""
    if len(joints) == 1:
        return np.array([-1])
    # csgraph reads a zero as "no edge": coincident joints get a tiny positive length instead
    lengths = np.maximum(cdist(joints, joints), 1e-12)
    np.fill_diagonal(lengths, 0)
    tree = minimum_spanning_tree(lengths)
    _, predecessors = breadth_first_order(tree, root, directed=False, return_predecessors=True)
    predecessors[root] = -1
    return predecessors.astype(np.int64)


def _root(parents: torch.Tensor) -> int:
    return int((parents < 0).nonzero()[0])


def score_baselines(
    data: str, num_points: int, max_joints: int, seed: int, blender_python: str | None
) -> dict[str, dict]:
    """Metrics of every baseline on every sample of `data` (all read as the "test" split), by name:
    `random` (skeleton and connectivity metrics), `spanning_tree` (connectivity), `nearest_bone`
    and `bone_heat` (skinning). `bone_heat` is `{"not_measured": why}` without `blender_python`;
    else it also holds `num_vertices` and `num_unweighted_vertices` (summed over shapes) and `failed`
    (one message per shape bone heat could not rig, scored as all vertices unweighted)."""
    config = ExampleConfig(num_points, max_joints, keep_mesh=True)
    stream = EvalStream("test", resolve_datasets(data, "test"), config, BATCH_SIZE, seed)
    random_skeleton, random_tree, spanning_tree = (
        SkeletonMetrics(),
        ConnectivityMetrics(),
        ConnectivityMetrics(),
    )
    nearest_bone = SkinningMetrics()
    rng = np.random.default_rng(seed)
    meshes, skins, keys = [], [], []  # for bone heat, rigged in one Blender process at the end
    for batch in stream:
        gt_joints, gt_parents, tolerance = zip(*(unpad(batch, i) for i in range(len(batch["points"]))))
        clouds = batch["points"].numpy()
        joints = [
            torch.from_numpy(F.random_surface_joints(c, len(j), rng)) for c, j in zip(clouds, gt_joints)
        ]
        # GT joints are in BFS order, the root first, as a random tree's are
        trees = [torch.from_numpy(random_tree_parents(len(j), rng)) for j in gt_joints]
        random_skeleton.update(joints, trees, gt_joints, gt_parents, tolerance)
        random_tree.update(trees, gt_joints, gt_parents)
        spanning_tree.update(
            [
                torch.from_numpy(spanning_tree_parents(j.numpy(), _root(p)))
                for j, p in zip(gt_joints, gt_parents)
            ],
            gt_joints,
            gt_parents,
        )
        # the shards are in the metric frame, as the GT joints are
        nearest_bone.update(
            [
                torch.from_numpy(nearest_bone_weights(v.numpy(), j.numpy(), p.numpy()))
                for v, j, p in zip(batch["mesh_vertices"], gt_joints, gt_parents)
            ],
            batch["mesh_skin"],
        )
        meshes += [
            tuple(x.numpy() for x in mesh)
            for mesh in zip(batch["mesh_vertices"], batch["mesh_faces"], gt_joints, gt_parents)
        ]
        skins += batch["mesh_skin"]
        keys += batch["__key__"]
    return {
        "random": random_skeleton.compute()
        | {k: v for k, v in random_tree.compute().items() if k != "num_shapes"},
        "spanning_tree": spanning_tree.compute(),
        "nearest_bone": nearest_bone.compute(),
        "bone_heat": (
            score_bone_heat(meshes, skins, keys, blender_python)
            if blender_python
            else {
                "not_measured": 'no interpreter with bpy given (pip install "bpy==4.5.*" in a '
                "virtual environment, then --blender-python)"
            }
        ),
    }


def score_bone_heat(meshes: list[tuple], skins: list[torch.Tensor], keys: list[str], python: str) -> dict:
    """Skinning metrics of Blender's automatic weights for (vertices, faces, GT joints, GT parents)
    `meshes` against their GT `skins`, with the vertex counts and the failures (`score_baselines`)."""
    metrics = SkinningMetrics()
    counts = {"num_vertices": 0, "num_unweighted_vertices": 0, "failed": []}
    weights = []
    for key, (vertices, _, joints, _), result in zip(keys, meshes, bone_heat_weights(meshes, python)):
        if isinstance(result, str):
            counts["failed"].append(f"{key}: {result}")
            result = (np.zeros((len(vertices), len(joints)), np.float32), len(vertices))
        weights.append(torch.from_numpy(result[0]))
        counts["num_vertices"] += len(vertices)
        counts["num_unweighted_vertices"] += result[1]
    if meshes:
        metrics.update(weights, skins)
    return metrics.compute() | counts
