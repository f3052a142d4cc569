"""Feature size: the per-GT-joint tolerance of joint IoU / precision / recall.

RigNet's author describes the feature size as the mean length of rays shot from a joint,
perpendicular to its bones, until they hit the surface (about half the local shape diameter). His
C++ tool was never released; this is our re-implementation of that description
(docs/metrics.md; definitions from ``dongyang-mt/RigNet`` ``evaluation/`` and
``zhan-xu/MoRig:utils/eval_utils.py``), written from scratch.

It needs the mesh, so compute it once per asset (e.g. when shards are written) and store it.
"""

from __future__ import annotations

import numpy as np
import trimesh

from rig_lightning.metrics._arrays import parents_array, points_array, to_numpy

#: Rays shot per incident bone (evenly spaced in the plane perpendicular to it).
NUM_RAYS = 14

# A joint without bones shoots 14 rays over the sphere: the 6 axis directions and the 8 cube
# diagonals, a deterministic and nearly uniform set of exactly 14.
_SPHERE_DIRECTIONS = np.concatenate(
    [
        np.concatenate([np.eye(3), -np.eye(3)]),
        np.stack(np.meshgrid([-1, 1], [-1, 1], [-1, 1], indexing="ij"), -1).reshape(-1, 3) / np.sqrt(3.0),
    ]
)

# Bones shorter than this have no usable direction; they are ignored for ray casting.
_MIN_BONE_LENGTH = 1e-9


def _perpendicular_fans(axes: np.ndarray) -> np.ndarray:
    """``[B, NUM_RAYS, 3]`` unit directions evenly spaced in the plane perpendicular to each unit
    axis of ``axes`` ``[B, 3]``."""
    helper = np.eye(3)[np.abs(axes).argmin(axis=1)]  # the world axis least aligned with the bone
    u = np.cross(axes, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(axes, u)
    angles = 2.0 * np.pi * np.arange(NUM_RAYS) / NUM_RAYS
    return np.cos(angles)[None, :, None] * u[:, None] + np.sin(angles)[None, :, None] * v[:, None]


def _rays(joints: np.ndarray, parents: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """All rays of a skeleton: the joint each starts from ``[R]`` and its direction ``[R, 3]``."""
    child = np.flatnonzero(parents >= 0)
    vec = joints[child] - joints[parents[child]]
    length = np.linalg.norm(vec, axis=1)
    keep = length > _MIN_BONE_LENGTH
    child, axes = child[keep], vec[keep] / length[keep, None]
    fans = _perpendicular_fans(axes).reshape(-1, 3)
    # A bone's perpendicular plane is the same at both of its ends, and flipping the axis maps the
    # fan of 14 directions onto itself, so one fan serves the child and the parent end.
    ends = np.concatenate([child, parents[child]])
    boneless = np.setdiff1d(np.arange(len(joints)), ends)
    origin_joint = np.concatenate(
        [
            np.repeat(child, NUM_RAYS),
            np.repeat(parents[child], NUM_RAYS),
            np.repeat(boneless, len(_SPHERE_DIRECTIONS)),
        ]
    )
    directions = np.concatenate([fans, fans, np.tile(_SPHERE_DIRECTIONS, (len(boneless), 1))])
    return origin_joint, directions


def feature_size(vertices, faces, joints, parents) -> np.ndarray:
    """Per-joint tolerance ``[K]`` (float64, in the frame of the inputs) by ray casting.

    For every joint and every bone incident to it (to its parent and to each child), 14 rays are
    shot from the joint, evenly spaced in the plane perpendicular to that bone; the feature size
    is the mean distance to the first surface hit over all rays that hit. A joint whose bones all
    have zero length, or that has none, shoots 14 rays over the sphere instead. When no ray hits
    (open or broken meshes) the distance to the nearest surface point is used.

    All rays of the shape go to trimesh in one call; trimesh uses Embree when ``embreex`` is
    installed (much faster) and its rtree-based intersector otherwise.
    """
    joints = points_array(joints)
    parents = parents_array(parents, len(joints))
    faces = to_numpy(faces).astype(np.int64).reshape(-1, 3)
    if len(faces) == 0:
        raise ValueError("feature_size needs a mesh with at least one face")
    mesh = trimesh.Trimesh(points_array(vertices), faces, process=False)
    origin_joint, directions = _rays(joints, parents)
    origins = joints[origin_joint]
    locations, index_ray, _ = mesh.ray.intersects_location(origins, directions, multiple_hits=False)
    # (with no hit at all, trimesh returns locations of shape (0,))
    distance = np.linalg.norm(np.reshape(locations, (-1, 3)) - origins[index_ray], axis=1)
    hit_joint = origin_joint[index_ray]
    total = np.bincount(hit_joint, weights=distance, minlength=len(joints))
    count = np.bincount(hit_joint, minlength=len(joints))
    size = np.divide(total, count, out=np.zeros(len(joints)), where=count > 0)
    missed = count == 0
    if missed.any():
        size[missed] = mesh.nearest.on_surface(joints[missed])[1]
    return size
