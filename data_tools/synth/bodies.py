"""Building blocks of every generator: a skeleton under construction with the solid parts its
joints move, and the shared limb, chain and curve builders.

Conventions for all builders: y is up, z is forward, x points to the creature's left; a
`side` of +1 is the left ("l_") and -1 the right ("r_"), mirrored across x = 0. Joints are added
parents first, so every parent index is smaller than its children's.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from rig_lightning.rig import MAX_JOINTS, axis_angle_matrices

from .sdf import Box, Cylinder, Ellipsoid, RoundCone, basis

X, Y, Z = np.eye(3)


def rotate(vector: np.ndarray, axis: np.ndarray, degrees: float) -> np.ndarray:
    """`vector` rotated about `axis` (any length) by `degrees`, right-handed."""
    axis = np.asarray(axis, float)
    matrix = axis_angle_matrices(axis[None] / np.linalg.norm(axis), np.deg2rad([degrees]))[0]
    return matrix @ np.asarray(vector, float)


def unit(vector: np.ndarray) -> np.ndarray:
    vector = np.asarray(vector, float)
    return vector / np.linalg.norm(vector)


def side_name(side: int, name: str) -> str:
    """'l_name' for side +1, 'r_name' for side -1."""
    return f"{'l' if side > 0 else 'r'}_{name}"


def mirror(point: np.ndarray, side: int) -> np.ndarray:
    """A point given for the left side (x > 0), placed on `side`."""
    return np.asarray(point, float) * np.array([side, 1.0, 1.0])


def bent_points(
    start: np.ndarray, direction: np.ndarray, lengths, bend_axis: np.ndarray, bends
) -> np.ndarray:
    """Points of a limb: segment i has length `lengths[i]` and turns by `bends[i]` degrees
    about `bend_axis` from the previous one (the first turns from `direction`)."""
    points = [np.asarray(start, float)]
    heading = unit(direction)
    for length, bend in zip(lengths, bends):
        heading = rotate(heading, bend_axis, bend)
        points.append(points[-1] + length * heading)
    return np.array(points)


def curve_points(
    rng: np.random.Generator,
    start,
    direction,
    length: float,
    segments: int,
    curl: float,
    wiggle: float,
    axis=None,
) -> np.ndarray:
    """Points of a curling chain (tail, tentacle, antenna): equal segments whose heading turns
    by about `curl` degrees in total about `axis` (random when None), which slowly twists,
    plus `wiggle` degrees of noise per segment."""
    heading = unit(direction)
    axis = np.cross(heading, rng.normal(size=3)) if axis is None else np.asarray(axis, float)
    points = [np.asarray(start, float)]
    for _ in range(segments):
        heading = rotate(heading, axis, curl / segments + rng.normal(0, wiggle))
        axis = rotate(axis, heading, rng.normal(0, 15))
        points.append(points[-1] + heading * length / segments)
    return np.array(points)


def segment_ellipsoid(a, b, width: float, height: float, up=Y, overhang: float = 0.5) -> Ellipsoid:
    """An ellipsoid around the segment a-b with half `width` sideways and half `height` along
    `up`. It reaches past both ends by `overhang` times its thinner radius, so the joints at
    the ends lie well inside and neighbouring segments merge without a waist."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    half = np.linalg.norm(b - a) / 2 + overhang * min(width, height)
    return Ellipsoid((a + b) / 2, np.array([width, height, half]), basis(b - a, up))


def sphere(center, radius: float) -> Ellipsoid:
    return Ellipsoid(np.asarray(center, float), np.full(3, float(radius)), np.eye(3))


def plate(a, b, chord: float, normal) -> Ellipsoid:
    """A flat ellipsoid (a fin, a wing, a feather fan) along a-b, reaching `chord` to either
    side of it, thin across `normal`; it is thickened to what the grid resolves when meshed."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    half = np.linalg.norm(b - a) / 2 + 0.25 * chord
    return Ellipsoid((a + b) / 2, np.array([chord, 1e-4, half]), basis(b - a, normal))


def box(center, half_extents, forward=Z, up=Y) -> Box:
    """A box with half extents (x, y, z) in the frame whose z is `forward` and y is `up`."""
    return Box(np.asarray(center, float), np.asarray(half_extents, float), basis(forward, up))


def cylinder(center, axis, radius: float, half_height: float) -> Cylinder:
    """A cylinder around `axis` through `center`."""
    return Cylinder(np.asarray(center, float), np.array([radius, radius, half_height]), basis(axis, Y))


@dataclass
class Body:
    """A rig under construction: joints (parents first) and the solid parts each one moves.

    `rigid` marks an articulated object, whose parts are skinned one-hot to their owner;
    `blend` is the smooth-union width of its surface; `variant` names the kind of shape and
    `pose` its rest pose. `items` are the loose layers it wears or holds (clothing and props,
    see `layers`), in layering order; `tags` name the optional feature (wings, whiskers, ...)
    each part belongs to, "" for the plain body.
    """

    variant: str
    rigid: bool = False
    blend: float = 0.0
    pose: str = "rest"
    positions: list = field(default_factory=list)
    parents: list = field(default_factory=list)
    names: list = field(default_factory=list)
    parts: list = field(default_factory=list)
    owners: list = field(default_factory=list)
    tags: list = field(default_factory=list)
    items: list = field(default_factory=list)
    _tag: str = ""

    @contextmanager
    def feature(self, name: str):
        """Tag the parts added inside the block as belonging to the feature `name`."""
        outer, self._tag = self._tag, name
        try:
            yield
        finally:
            self._tag = outer

    def features(self) -> list[str]:
        """The optional features this body has, sorted."""
        return sorted(set(self.tags) - {""})

    def parts_of(self, joints) -> tuple[int, ...]:
        """Indices of the parts moved by any of `joints`."""
        joints = set(joints)
        return tuple(i for i, owner in enumerate(self.owners) if owner in joints)

    def surface(self, joints, origin, direction, reach: float = 1.0) -> np.ndarray:
        """Where the ray from `origin` along `direction` first leaves the parts of `joints`
        (to 1/200 of `reach`), to rest an accessory on them."""
        along = np.linspace(0, reach, 201)
        points = np.asarray(origin, float) + np.outer(along, unit(direction))
        inside = np.min([self.parts[i].sdf(points) for i in self.parts_of(joints)], 0) < 0
        return points[int(np.argmin(inside)) if not inside.all() else -1]

    def wear(self, item) -> None:
        """Add a loose layer (a `layers.Shell` or `layers.Prop`) over what is there already."""
        self.items.append(item)

    def room(self) -> int:
        """How many joints may still be added."""
        return MAX_JOINTS - len(self.names)

    def joint(self, name: str, position, parent: int = -1) -> int:
        """Add a joint and return its index."""
        if self.room() <= 0:
            raise ValueError(f"{self.variant}: more than {MAX_JOINTS} joints")
        if name in self.names:
            raise ValueError(f"{self.variant}: duplicate joint name {name}")
        self.positions.append(np.asarray(position, float))
        self.parents.append(parent)
        self.names.append(name)
        return len(self.names) - 1

    def part(self, primitive, owner: int) -> None:
        """Add a solid part moved by joint `owner`."""
        self.parts.append(primitive)
        self.owners.append(owner)
        self.tags.append(self._tag)

    def bone(self, a: int, b: int, ra: float, rb: float) -> None:
        """A tapered capsule from joint a to joint b, moved by a."""
        self.part(RoundCone(self.positions[a], self.positions[b], ra, rb), a)

    def lump(self, a: int, b: int, width: float, height: float, up=Y, start=None) -> None:
        """Flesh around the bone from joint a to joint b (a hand, a foot, a jaw, a snout), moved
        by a: an ellipsoid from `start` (default: joint a) to b, and a capsule core along the
        bone so that b, at the ellipsoid's tip, still lies well inside."""
        start = self.positions[a] if start is None else start
        self.part(segment_ellipsoid(start, self.positions[b], width, height, up), a)
        self.bone(a, b, min(width, height) * 0.6, min(width, height) * 0.4)

    def chain(
        self, parent: int, points: np.ndarray, radii, names: list[str], connect: bool = True
    ) -> list[int]:
        """Joints at `points` (one name each), each the child of the one before and the first
        a child of `parent`, with a capsule along every link. `radii` has one radius per point;
        with `connect`, a capsule also joins `parent` to the first point (with radius radii[0])."""
        indices = []
        for name, point in zip(names, points):
            indices.append(self.joint(name, point, indices[-1] if indices else parent))
        if connect and parent >= 0:
            self.bone(parent, indices[0], radii[0], radii[0])
        for i in range(len(indices) - 1):
            self.bone(indices[i], indices[i + 1], radii[i], radii[i + 1])
        return indices

    def trunk(self, parent: int, points: np.ndarray, names: list[str], widths, heights, up=Y) -> list[int]:
        """Joints at `points[1:]` (`points[0]` is the position of `parent`) inside a smooth body
        of half `widths[i]` x `heights[i]` at point i (a torso, a fish, an abdomen).

        The body is a row of overlapping ellipsoids, spaced closely enough (a fraction of the
        body's thickness) that their union has no waist between them; each is moved by the
        joint where its segment starts.
        """
        indices = [parent]
        for name, point in zip(names, points[1:]):
            indices.append(self.joint(name, point, indices[-1]))
        points, widths, heights = (np.asarray(x, float) for x in (points, widths, heights))
        for i in range(len(points) - 1):
            a, b = points[i], points[i + 1]
            thinnest = min(widths[i : i + 2].min(), heights[i : i + 2].min())
            count = max(1, int(np.ceil(np.linalg.norm(b - a) / (0.6 * thinnest))))
            for t in (np.arange(count) + 0.5) / count:
                centre = a + t * (b - a)
                half = (b - a) * 0.8 / count
                width, height = (
                    (1 - t) * widths[i] + t * widths[i + 1],
                    (1 - t) * heights[i] + t * heights[i + 1],
                )
                self.part(
                    segment_ellipsoid(centre - half, centre + half, width, height, up, overhang=0.3),
                    indices[i],
                )
        return indices[1:]


def chain_names(prefix: str, count: int) -> list[str]:
    """`prefix_1 .. prefix_{count-1}` and a last `prefix_end` (the end effector)."""
    return [f"{prefix}_{i}" for i in range(1, count)] + [f"{prefix}_end"]


def tapered(start: float, stop: float, count: int) -> np.ndarray:
    """`count` radii going linearly from `start` to `stop`."""
    return np.linspace(start, stop, count)
