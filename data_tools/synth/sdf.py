"""Signed distance primitives and their union, evaluated on points or on a voxel grid.

Distances are negative inside. Each primitive knows its signed distance, a bounding box, a rough
surface area (to choose the meshing resolution) and how to thicken itself to a minimum radius
(so no part is thinner than the grid can resolve). Shapes follow Inigo Quilez's distance
functions (https://iquilezles.org/articles/distfunctions/).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np


def basis(axis: np.ndarray, up_hint: np.ndarray) -> np.ndarray:
    """Rotation whose third column is `axis` (normalised) and second is `up_hint` made
    orthogonal to it; columns are the local x, y, z axes in world coordinates."""
    z = np.asarray(axis, float) / np.linalg.norm(axis)
    y = np.asarray(up_hint, float) - np.dot(up_hint, z) * z
    if np.linalg.norm(y) < 1e-6:  # hint parallel to the axis: any perpendicular will do
        y = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    y /= np.linalg.norm(y)
    return np.stack([np.cross(y, z), y, z], 1)


@dataclass(frozen=True)
class RoundCone:
    """A capsule whose radius tapers linearly from `ra` at `a` to `rb` at `b`."""

    a: np.ndarray
    b: np.ndarray
    ra: float
    rb: float

    def sdf(self, p: np.ndarray) -> np.ndarray:
        ba = self.b - self.a
        l2 = float(ba @ ba)
        rr = self.ra - self.rb
        a2 = l2 - rr * rr
        if a2 <= 1e-12:  # one end sphere swallows the other
            big = (self.a, self.ra) if self.ra >= self.rb else (self.b, self.rb)
            return np.linalg.norm(p - big[0], axis=1) - big[1]
        pa = p - self.a
        y = pa @ ba
        z = y - l2
        x2 = np.sum((pa * l2 - y[:, None] * ba) ** 2, axis=1)
        y2, z2 = y * y * l2, z * z * l2
        k = np.sign(rr) * rr * rr * x2
        side = (np.sqrt(x2 * a2 / l2) + y * rr) / l2 - self.ra
        near_b = np.sqrt(x2 + z2) / l2 - self.rb
        near_a = np.sqrt(x2 + y2) / l2 - self.ra
        return np.where(np.sign(z) * a2 * z2 > k, near_b, np.where(np.sign(y) * a2 * y2 < k, near_a, side))

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        r = max(self.ra, self.rb)
        return np.minimum(self.a, self.b) - r, np.maximum(self.a, self.b) + r

    def area(self) -> float:
        slant = np.hypot(np.linalg.norm(self.b - self.a), self.ra - self.rb)
        return float(np.pi * (self.ra + self.rb) * slant + np.pi * (self.ra**2 + self.rb**2))

    def floored(self, radius: float) -> RoundCone:
        return replace(self, ra=max(self.ra, radius), rb=max(self.rb, radius))


@dataclass(frozen=True)
class _Oriented:
    """A shape in its own frame: local = (p - center) @ rotation."""

    center: np.ndarray
    size: np.ndarray  # per-axis half extents (radii)
    rotation: np.ndarray

    def local(self, p: np.ndarray) -> np.ndarray:
        return (p - self.center) @ self.rotation

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        half = np.abs(self.rotation) @ self.size  # box of the rotated extents
        return self.center - half, self.center + half

    def floored(self, radius: float) -> _Oriented:
        return replace(self, size=np.maximum(self.size, radius))


class Ellipsoid(_Oriented):
    """An ellipsoid with radii `size` (an approximate distance, exact on the surface)."""

    def sdf(self, p: np.ndarray) -> np.ndarray:
        q = self.local(p)
        k0 = np.linalg.norm(q / self.size, axis=1)
        k1 = np.maximum(np.linalg.norm(q / self.size**2, axis=1), 1e-12)
        return k0 * (k0 - 1.0) / k1

    def area(self) -> float:
        a, b, c = self.size**1.6075  # Knud Thomsen's approximation
        return float(4 * np.pi * ((a * b + a * c + b * c) / 3) ** (1 / 1.6075))


class Box(_Oriented):
    """A box with half extents `size`, its edges rounded by a tenth of its thinnest side."""

    def sdf(self, p: np.ndarray) -> np.ndarray:
        rounding = 0.1 * float(self.size.min())
        q = np.abs(self.local(p)) - (self.size - rounding)
        outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
        return outside + np.minimum(q.max(1), 0.0) - rounding

    def area(self) -> float:
        x, y, z = self.size
        return float(8 * (x * y + y * z + z * x))


class Cylinder(_Oriented):
    """A cylinder along its local z: `size` = (radius, radius, half height), edges rounded."""

    def sdf(self, p: np.ndarray) -> np.ndarray:
        rounding = 0.1 * float(self.size.min())
        q = self.local(p)
        d = np.stack([np.hypot(q[:, 0], q[:, 1]) - self.size[0], np.abs(q[:, 2]) - self.size[2]], 1)
        d += rounding
        return np.minimum(d.max(1), 0.0) + np.linalg.norm(np.maximum(d, 0.0), axis=1) - rounding

    def area(self) -> float:
        r, _, half = self.size
        return float(2 * np.pi * r * (2 * half + r))


@dataclass(frozen=True)
class Slab:
    """A triangle a-b-c thickened by `radius` on both sides (a wing membrane, a cape panel)."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    radius: float

    def sdf(self, p: np.ndarray) -> np.ndarray:
        a, b, c = self.a, self.b, self.c
        normal = np.cross(b - a, a - c)
        # inside the prism over the triangle the nearest point is on its plane, else on an edge
        edges = [(a, b), (b, c), (c, a)]
        inside = sum(np.sign((p - start) @ np.cross(end - start, normal)) for start, end in edges) >= 2
        to_plane = np.abs((p - a) @ normal) / np.linalg.norm(normal)
        to_edge = np.min([_to_segment(p, start, end) for start, end in edges], 0)
        return np.where(inside, to_plane, to_edge) - self.radius

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        corners = np.stack([self.a, self.b, self.c])
        return corners.min(0) - self.radius, corners.max(0) + self.radius

    def area(self) -> float:
        return float(np.linalg.norm(np.cross(self.b - self.a, self.c - self.a)))  # both faces

    def floored(self, radius: float) -> Slab:
        return replace(self, radius=max(self.radius, radius))


def _to_segment(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip((p - a) @ ab / float(ab @ ab), 0.0, 1.0)
    return np.linalg.norm(p - a - t[:, None] * ab, axis=1)


@dataclass(frozen=True)
class Bulge:
    """A ball of `radius` resting on the surface point `anchor`, its centre one radius out along
    the unit `normal`: it keeps resting there when thickened (an eyeball)."""

    anchor: np.ndarray
    normal: np.ndarray
    radius: float

    def centre(self) -> np.ndarray:
        return self.anchor + self.normal * self.radius

    def sdf(self, p: np.ndarray) -> np.ndarray:
        return np.linalg.norm(p - self.centre(), axis=1) - self.radius

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.centre() - self.radius, self.centre() + self.radius

    def area(self) -> float:
        return float(4 * np.pi * self.radius**2)

    def floored(self, radius: float) -> Bulge:
        return replace(self, radius=max(self.radius, radius))


Primitive = RoundCone | Ellipsoid | Box | Cylinder | Slab | Bulge


def smooth_min(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    """Polynomial smooth minimum: min(a, b) rounded over a band of width `k` (hard when k=0)."""
    if k <= 0:
        return np.minimum(a, b)
    h = np.maximum(k - np.abs(a - b), 0.0) / k
    return np.minimum(a, b) - h * h * k * 0.25


@dataclass
class Union:
    """The (smooth) union of primitives, folded in list order so every evaluation agrees."""

    parts: list
    blend: float = 0.0

    def sdf(self, p: np.ndarray) -> np.ndarray:
        """Signed distance of the union at points (N, 3)."""
        value = np.full(len(p), np.inf)
        for part in self.parts:
            value = smooth_min(value, part.sdf(p), self.blend)
        return value

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        boxes = [part.bounds() for part in self.parts]
        return np.min([b[0] for b in boxes], 0), np.max([b[1] for b in boxes], 0)

    def grid(self, origin: np.ndarray, step: float, shape: tuple[int, int, int]) -> np.ndarray:
        """Values on the grid `origin + step * (i, j, k)`.

        Each primitive is evaluated only in its own box widened by a margin; beyond it the union
        is positive anyway, so cells far from every part keep the margin value. That is exact
        wherever marching cubes reads it (cells that cross the surface) and much cheaper than
        evaluating every part everywhere.
        """
        margin = 2 * step + self.blend
        values = np.full(shape, margin)
        for part in self.parts:
            window = on_grid(part, origin, step, shape, margin)
            if window is not None:
                values[window[0]] = smooth_min(values[window[0]], window[1], self.blend)
        return values


def on_grid(
    part, origin: np.ndarray, step: float, shape: tuple[int, int, int], margin: float
) -> tuple[tuple[slice, ...], np.ndarray] | None:
    """The block of nodes of the grid `origin + step * (i, j, k)` within `margin` of the part's
    box, and the part's signed distance on it; None when the block is empty."""
    low, high = part.bounds()
    start = np.clip(np.floor((low - margin - origin) / step).astype(int), 0, shape)
    stop = np.clip(np.ceil((high + margin - origin) / step).astype(int) + 1, 0, shape)
    if np.any(stop <= start):
        return None
    ranges = [origin[d] + step * np.arange(start[d], stop[d]) for d in range(3)]
    points = np.stack(np.meshgrid(*ranges, indexing="ij"), -1).reshape(-1, 3)
    return tuple(slice(a, b) for a, b in zip(start, stop)), part.sdf(points).reshape(stop - start)
