"""Ground-truth skin weights for a generated body.

In our forward kinematics a joint rotates about its own position and carries its children, so
the bone parent -> child is moved by the parent: a vertex belongs to the parents of the bones it
lies near. Creatures blend these smoothly, in two softmaxes whose temperatures are proportional
to the vertex's distance to its nearest bone (the local radius), so blend zones scale with the
thickness of the limb:

- over joints: the negative distance from the vertex to each joint's bones, restricted to the
  lineage (ancestors and descendants a few hops away) of a joint that owns solid parts, so that
  touching limbs (two thighs, neighbouring tentacles) do not bleed into each other;
- over those owners: the negative signed distance to each owner's parts, which mixes the
  restricted softmaxes of neighbouring parts across the smooth seams where they merge.

Articulated objects are rigid: each vertex goes wholly to the joint that moves its nearest part.
So are rigid items (props, helmets, belts: see `layers`), wholly to the joint that carries them;
cloth is skinned as the body is, from the body parts under it.
"""

from __future__ import annotations

import numpy as np

from .bodies import Body
from .meshing import Solid

TEMPERATURE = 0.35  # softmax temperature, in units of the local radius
LINEAGE_HOPS = 3  # how far up or down the tree a part's influences may reach
MIN_WEIGHT = 1e-2  # smaller weights are dropped, as engines prune them (shards store non-zeros)
MIN_RADIUS_STEPS = 4.0  # the local radius used for temperatures, at least this many voxels


def segment_distances(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances (N, S) from points (N, 3) to segments a-b (S, 3 each)."""
    ab = b - a
    t = np.einsum("nsd,sd->ns", points[:, None] - a[None], ab) / np.maximum((ab * ab).sum(1), 1e-18)
    closest = a[None] + np.clip(t, 0, 1)[..., None] * ab[None]
    return np.linalg.norm(points[:, None] - closest, axis=2)


def lineage(parents: np.ndarray, hops: int = LINEAGE_HOPS) -> np.ndarray:
    """(K, K) True where one joint is the other, or its ancestor within `hops` generations."""
    related = np.eye(len(parents), dtype=bool)
    for joint in range(len(parents)):
        ancestor = joint
        for _ in range(hops):
            ancestor = parents[ancestor]
            if ancestor < 0:
                break
            related[joint, ancestor] = related[ancestor, joint] = True
    return related


def owner_distances(part_distances: np.ndarray, owners: list[int], num_joints: int) -> np.ndarray:
    """(V, K) signed distance from each vertex to the parts each joint moves (inf if none),
    from the distances (P, V) of every part."""
    distances = np.full((part_distances.shape[1], num_joints), np.inf)
    for owner in np.unique(owners):
        distances[:, owner] = part_distances[np.asarray(owners) == owner].min(0)
    return distances


def softmin(distances: np.ndarray, temperature: np.ndarray) -> np.ndarray:
    """Row-wise softmax of -distances / temperature (inf distances get weight 0)."""
    nearest = distances.min(1, keepdims=True)
    weights = np.exp(-(distances - nearest) / temperature)
    return weights / weights.sum(1, keepdims=True)


def bone_distances(vertices: np.ndarray, joints: np.ndarray, parents: np.ndarray, owners) -> np.ndarray:
    """(V, K) distance from each vertex to the nearest bone each joint moves (inf if none).

    A joint moves the bones to its children; a leaf that owns a part moves that part, and
    stands for it as a point at its own position.
    """
    num_joints = len(joints)
    child = np.flatnonzero(parents >= 0)
    leaves = set(range(num_joints)) - set(parents[child].tolist())
    owning_leaves = sorted(leaves & set(owners))
    starts = np.concatenate([joints[parents[child]], joints[owning_leaves]])
    ends = np.concatenate([joints[child], joints[owning_leaves]])
    segment_owner = np.concatenate([parents[child], owning_leaves]).astype(int)
    per_segment = segment_distances(vertices, starts, ends)
    distances = np.full((len(vertices), num_joints), np.inf)
    for joint in np.unique(segment_owner):
        distances[:, joint] = per_segment[:, segment_owner == joint].min(1)
    return distances


def skin_weights(solid: Solid, body: Body) -> np.ndarray:
    """Skin weights (V, K), rows summing to 1, for the vertices of `solid`, meshed from `body`."""
    joints = np.asarray(body.positions)
    parents = np.asarray(body.parents)
    to_parts = owner_distances(solid.part_distances, body.owners, len(joints))
    if body.rigid:
        weights = np.zeros(to_parts.shape, np.float32)
        weights[np.arange(len(to_parts)), to_parts.argmin(1)] = 1
        return weights
    to_bones = bone_distances(solid.vertices, joints, parents, body.owners)
    # A limb only a few voxels thick still gets a blend zone a few vertices wide.
    radius = np.maximum(to_bones.min(1, keepdims=True), MIN_RADIUS_STEPS * solid.step)
    temperature = TEMPERATURE * radius
    part_share = softmin(to_parts, temperature)
    related = lineage(parents)
    rigid = np.zeros(len(to_parts), bool)
    weights = np.zeros(to_bones.shape)
    for layer, item in enumerate(solid.layers.items, 1):
        if item.owner is not None:  # rigid: wholly on the joint that carries it
            rows = solid.labels == layer
            rigid |= rows
            weights[rows, item.owner] = 1
    for owner in np.unique(body.owners):
        rows = np.flatnonzero((part_share[:, owner] >= MIN_WEIGHT) & ~rigid)
        kin = np.flatnonzero(related[owner])  # the softmax outside the lineage is zero
        block = np.ix_(rows, kin)
        weights[block] += part_share[rows, owner, None] * softmin(to_bones[block], temperature[rows])
    return sparsified(weights)


def sparsified(weights: np.ndarray) -> np.ndarray:
    """Rows normalised, weights under MIN_WEIGHT dropped, normalised again, as float32."""
    weights = weights / weights.sum(1, keepdims=True)
    weights[weights < MIN_WEIGHT] = 0
    return (weights / weights.sum(1, keepdims=True)).astype(np.float32)
