"""The Python API: a mesh in, a rig out, in three lines.

    import trimesh, rig_lightning
    mesh = trimesh.load("creature.obj", force="mesh")
    rig = rig_lightning.rig_mesh(mesh.vertices, mesh.faces)  # the shipped model

`rig_mesh` runs what `rig-lightning rig` runs for one mesh (docs/downstream.md): the mesh moved
to the model input frame, the best of `samples` generated skeletons, skin weights for every
vertex, and the joints moved back to the mesh's own units and placement.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from rig_lightning.inference import RigOptions, generate_skeleton, generation_options, skin_mesh
from rig_lightning.io.mesh import check_mesh
from rig_lightning.model import RigAnything
from rig_lightning.model_files import load_model as load_model_file
from rig_lightning.model_files import resolve_model_path
from rig_lightning.rig import Frame


@dataclass
class MeshRig:
    """A generated rig of a mesh, in the mesh's own units.

    joints: (K, 3) float32; parents: (K,) int64, -1 for the root, parents[k] < k otherwise;
    names: K joint names; skin_weights: (V, K) float32 over the mesh's vertices, rows summing to
    1 (at most 4 non-zero, as glTF skins hold); score: the mean log-probability the model gave
    the skeleton's choices (higher: more self-consistent).
    """

    joints: np.ndarray
    parents: np.ndarray
    names: list[str]
    skin_weights: np.ndarray
    score: float


def load_model(path: str | None = None) -> RigAnything:
    """The network in eval mode on the CPU: from an exported folder or a `.ckpt`, or the model
    shipped inside the package when `path` is None; its `generation` holds the settings
    `rig_mesh` samples with by default (`GenerationSettings`)."""
    return load_model_file(resolve_model_path(path))


def rig_mesh(
    vertices,
    faces,
    *,
    model: RigAnything | str | None = None,
    samples: int | None = None,
    seed: int = 0,
    max_joints: int | None = None,
    temperature: float | None = None,
    pointer_temperature: float | None = None,
) -> MeshRig:
    """Rig a triangle mesh: (V, 3) vertices and (F, 3) vertex indices (numpy arrays, lists or
    anything array-like, in any units). `model`: a loaded network, a path as for `load_model`,
    or None (the shipped model). `samples` skeletons are generated and the best-scored is kept;
    `seed` makes the result repeatable; `max_joints` caps the joints (default: the model's
    limit). `samples`, `temperature` and `pointer_temperature` default to the model's generation
    settings (`load_model`; a model without them: 4 samples at temperature 1.0). Raises
    RigFileError (a bad mesh) or ModelError, a ValueError (bad settings)."""
    vertices = np.asarray(vertices, np.float32)
    faces = np.asarray(faces, np.int64)
    check_mesh(vertices, faces, "mesh")
    network = model if isinstance(model, RigAnything) else load_model(model)
    options = RigOptions(
        seed=seed,
        **generation_options(
            network, samples, temperature, pointer_temperature, max_joints, RigOptions.samples
        ),
    )
    frame = Frame.of(vertices)
    unit = frame.to_unit(vertices)
    with torch.inference_mode():
        skeleton, points, normals = generate_skeleton(network, unit, faces, options)
        weights, _ = skin_mesh(network, points, normals, skeleton, unit, faces, options)
    joints = frame.from_unit(skeleton.joints.numpy()).astype(np.float32)
    names = [f"joint_{k}" for k in range(len(joints))]
    return MeshRig(joints, skeleton.parents.numpy().astype(np.int64), names, weights, skeleton.score)
