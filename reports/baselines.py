"""The baselines of the results report, scored on the GT skeleton or GT joints of a test set.

- Skinning, nearest bone: every vertex wholly to the joint that moves its nearest bone (a joint
  moves the bones to its children; a leaf stands for itself as a point), by Euclidean distance
  to the bone segments, a rule of the kind of Blender's "envelope" weights. It is the distance
  the synthetic generator's own ground truth is blended from (`data_tools.synth.skinning`), so on
  synthetic data it is a strong baseline: what it misses are the GT's smooth blends.
- Skinning, Blender's automatic weights (bone heat): not measured yet (it needs `bpy`, which this
  machine cannot install); the report says so instead of giving a number.
- Joints, random surface points: as many input points as the shape has GT joints, drawn at
  random, the "learned nothing" level of the joint metrics (training logs it as random_cd_j2j).
- Connectivity, minimum spanning tree: the tree over the GT joints of least total bone length,
  rooted at the GT root, a rule that needs no learning.

Each is scored with the same metric classes as the models (`rig_lightning.metrics`), on the
same examples as `rig-lightning evaluate` reads (its evaluation stream, same seed).
"""
from __future__ import annotations

import importlib.util

import numpy as np
import torch
from scipy.sparse.csgraph import breadth_first_order, minimum_spanning_tree
from scipy.spatial.distance import cdist

from data_tools.synth.skinning import bone_distances
from rig_lightning.data import EvalStream, ExampleConfig, resolve_datasets
from rig_lightning.metrics import ConnectivityMetrics, SkinningMetrics
from rig_lightning.metrics import functional as F
from rig_lightning.training import unpad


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


def score_baselines(data: str, num_points: int, max_joints: int, seed: int, batch_size: int = 8) -> dict:
    """Skinning and connectivity metrics of the baselines on every sample of `data`."""
    config = ExampleConfig(num_points, max_joints, keep_mesh=True)
    stream = EvalStream("test", resolve_datasets(data, "test"), config, batch_size, seed)
    nearest_bone, spanning_tree = SkinningMetrics(), ConnectivityMetrics()
    random_points, rng = [], np.random.default_rng(seed)
    for batch in stream:
        gt = [unpad(batch, i)[:2] for i in range(len(batch["points"]))]
        for cloud, (joints, _), tolerance in zip(batch["points"].numpy(), gt, batch["feature_size"].numpy()):
            chosen = F.random_surface_joints(cloud, len(joints), rng)
            scores = F.joint_matching(chosen, joints.numpy(), tolerance[: len(joints)])
            random_points.append(scores | {"cd_j2j": F.cd_j2j(chosen, joints.numpy())})
        # the shards are in the metric frame, as the GT joints are
        nearest_bone.update(
            [torch.from_numpy(nearest_bone_weights(v.numpy(), j.numpy(), p.numpy()))
             for v, (j, p) in zip(batch["mesh_vertices"], gt)],
            batch["mesh_skin"],
        )
        spanning_tree.update(
            [torch.from_numpy(spanning_tree_parents(j.numpy(), int((p < 0).nonzero()[0]))) for j, p in gt],
            [j for j, _ in gt], [p for _, p in gt],
        )
    return {
        "random_points": {key: float(np.mean([row[key] for row in random_points])) for key in random_points[0]},
        "nearest_bone": nearest_bone.compute(),
        "spanning_tree": spanning_tree.compute(),
        "bpy_installed": importlib.util.find_spec("bpy") is not None,  # bone heat: not measured
    }
