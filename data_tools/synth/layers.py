"""Loose layers over a creature's body: clothing-like shells and rigid props (a hat, a sword,
eyeballs), meshed with the body as one signed distance but kept a clearance away from it, so
that each is its own closed piece while the body stays one piece.

Layers are stacked in order: every layer is cut back to `gap` outside the union of the body and
the layers before it, so no two layers touch and the union's zero level is a set of nested or
separate closed surfaces (its faces never cross). The body itself is never cut, so its joints
stay as deep inside it as the builder put them.

A shell is the surface a little outside the body parts it covers (and of `hulls`, shapes it drapes
over that are not solid themselves, such as the cone of a skirt), `thickness` thick. Body parts
that it does not cover keep it away too, so a neck, a forearm or a leg that passes through
a shirt, a sleeve or a skirt leaves an opening around it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .sdf import Union, on_grid, smooth_min

GAP_VOXELS = 1.8  # the narrowest clearance between two surfaces that the grid keeps open
SHELL_VOXELS = 2.0  # the thinnest shell: every grid line across it meets a node inside
PROP_VOXELS = 1.3  # the thinnest prop radius (as body parts)


@dataclass(frozen=True)
class Shell:
    """A garment or a rigid shell over the body parts with indices `covers` (and the `hulls`);
    kept where (p - point) . normal <= 0 for every (point, normal) of `cuts`. `owner` is the
    joint a rigid shell (a helmet, a belt) moves with wholly; None for cloth, skinned like the
    body under it. `over` counts the shells it is worn over (a belt over trousers: 1).

    Its sizes follow the grid: `gap` (clearance from the layers below), `offset` (from the
    parts it covers to its inside) and `thickness` are set by `floored`, as thin and as close
    as the grid resolves, so shells stacked `over` one another fit exactly.
    """

    kind: str
    covers: tuple[int, ...]
    hulls: tuple = ()
    cuts: tuple = ()
    owner: int | None = None
    over: int = 0
    gap: float = 0.0
    offset: float = 0.0
    thickness: float = 0.0

    def floored(self, step: float) -> Shell:
        gap, thickness = GAP_VOXELS * step, SHELL_VOXELS * step
        return replace(self, gap=gap, offset=gap + self.over * (gap + thickness), thickness=thickness)

    def reach(self) -> float:
        return self.offset + self.thickness


@dataclass(frozen=True)
class Prop:
    """A rigid part (union of primitives `parts`) moved wholly by joint `owner`, cut back from
    the layers under it (a hat's crown takes the shape of the head it sits on)."""

    kind: str
    owner: int
    parts: tuple
    min_voxels: float = PROP_VOXELS  # thinnest radius when meshed (eyeballs stay round)
    gap: float = 0.0  # clearance from the layers below, set by `floored`

    def floored(self, step: float) -> Prop:
        parts = tuple(part.floored(self.min_voxels * step) for part in self.parts)
        return replace(self, parts=parts, gap=GAP_VOXELS * step)


Item = Shell | Prop


@dataclass
class Layers:
    """The body (a smooth union of parts) and the items over it, in layering order."""

    body: Union
    items: list

    def area(self) -> float:
        """Rough surface area, to choose the voxel size: a shell has two sides."""
        parts = self.body.parts
        area = sum(part.area() for part in parts)
        for item in self.items:
            if isinstance(item, Shell):
                area += 2 * sum(parts[i].area() for i in item.covers)
            else:
                area += sum(part.area() for part in item.parts)
        return float(area)

    def thickened(self, step: float, min_radius: float) -> Layers:
        """Every part at least `min_radius` thick, every gap and shell as wide as a grid of
        `step` resolves."""
        body = Union([part.floored(min_radius) for part in self.body.parts], self.body.blend)
        return Layers(body, [item.floored(step) for item in self.items])

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        low, high = self.body.bounds()
        for item in self.items:
            if isinstance(item, Shell):
                boxes = [self.body.parts[i].bounds() for i in item.covers] + [
                    hull.bounds() for hull in item.hulls
                ]
                grow = item.reach()
            else:
                boxes, grow = [part.bounds() for part in item.parts], 0.0
            low = np.minimum(low, np.min([box[0] for box in boxes], 0) - grow)
            high = np.maximum(high, np.max([box[1] for box in boxes], 0) + grow)
        return low, high

    def evaluate(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """At points (N, 3): the signed distance of every body part (P, N), and of every
        layer (1 + items, N): the body first, then each item as it is cut back."""
        distances = np.stack([part.sdf(points) for part in self.body.parts])
        body = _fold(distances, self.body.blend)
        raws = [self._raw_at(item, points, distances) for item in self.items]
        return distances, self._stack(body, raws)

    def sdf(self, points: np.ndarray) -> np.ndarray:
        """Signed distance of the union of all layers at points (N, 3)."""
        return self.evaluate(points)[1].min(0)

    def _raw_at(self, item: Item, points: np.ndarray, distances: np.ndarray) -> np.ndarray:
        if isinstance(item, Prop):
            return np.min([part.sdf(points) for part in item.parts], 0)
        covered = [distances[i] for i in item.covers] + [hull.sdf(points) for hull in item.hulls]
        cuts = [(points - point) @ normal for point, normal in item.cuts]
        return _shell(_fold(covered, self.body.blend), item, cuts)

    def _stack(self, body: np.ndarray, raws: list[np.ndarray]) -> np.ndarray:
        """The layers' values from the body's and the items' own (uncut) values."""
        rows, below = [body], body
        for item, raw in zip(self.items, raws):
            value = np.maximum(raw, item.gap - below)
            rows.append(value)
            below = np.minimum(below, value)
        return np.stack(rows)

    def grid(self, origin: np.ndarray, step: float, shape: tuple[int, int, int]) -> np.ndarray:
        """Values of the union of all layers on the grid `origin + step * (i, j, k)`.

        As in `Union.grid`, each primitive is evaluated only near its box, and nodes farther
        away keep a margin value; margins are wide enough that every cut (a clearance, an
        offset) reads true distances wherever it can matter.
        """
        blend = self.body.blend
        clearance = max((item.gap for item in self.items), default=0.0)
        margin = 2 * step + blend + clearance
        shells = [item for item in self.items if isinstance(item, Shell)]
        shell_margin = [margin + shell.reach() for shell in shells]
        covers = [set(shell.covers) for shell in shells]
        body = np.full(shape, margin)
        covered = [np.full(shape, m) for m in shell_margin]
        for index, part in enumerate(self.body.parts):
            wide = max([m for m, c in zip(shell_margin, covers) if index in c], default=margin)
            window = on_grid(part, origin, step, shape, wide)
            if window is None:
                continue
            block, distance = window
            body[block] = smooth_min(body[block], distance, blend)
            for values, c in zip(covered, covers):
                if index in c:
                    values[block] = smooth_min(values[block], distance, blend)
        axes = [origin[d] + step * np.arange(shape[d]) for d in range(3)]
        raws, shell_index = [], 0
        for item in self.items:
            if isinstance(item, Prop):
                raw = np.full(shape, 2 * step + clearance)
                for part in item.parts:
                    window = on_grid(part, origin, step, shape, 2 * step + clearance)
                    if window is not None:
                        raw[window[0]] = np.minimum(raw[window[0]], window[1])
            else:
                values = covered[shell_index]
                for hull in item.hulls:
                    window = on_grid(hull, origin, step, shape, shell_margin[shell_index])
                    if window is not None:
                        values[window[0]] = smooth_min(values[window[0]], window[1], blend)
                cuts = [
                    sum(
                        (axes[d] - point[d]).reshape([-1 if e == d else 1 for e in range(3)]) * normal[d]
                        for d in range(3)
                    )
                    for point, normal in item.cuts
                ]
                raw = _shell(values, item, cuts)
                shell_index += 1
            raws.append(raw)
        return self._stack(body, raws).min(0)


def _fold(values: list[np.ndarray] | np.ndarray, blend: float) -> np.ndarray:
    """The smooth union of distance rows, folded in order (as `Union` does)."""
    result = np.full(np.shape(values[0]), np.inf)
    for value in values:
        result = smooth_min(result, value, blend)
    return result


def _shell(covered: np.ndarray, shell: Shell, cuts: list[np.ndarray]) -> np.ndarray:
    """A shell's own value: between `offset` and `offset + thickness` outside what it covers,
    and behind every cut."""
    value = np.abs(covered - shell.offset - shell.thickness / 2) - shell.thickness / 2
    for cut in cuts:
        value = np.maximum(value, cut)
    return value
