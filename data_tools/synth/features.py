"""Optional features that several kinds of creature share: horns, whiskers, membrane wings,
capes and eyeballs. Each tags its parts with the feature's name (see `Body.feature`), which is
what the asset's meta lists under "features".

Whiskers, wing membranes and capes are thin: their parts are as thin as the grid resolves (the
mesher thickens them to its thinnest radius), and the joints inside them lie on their middle.
"""

from __future__ import annotations

import numpy as np

from .bodies import Body, bent_points, chain_names, curve_points, mirror, side_name, tapered, unit
from .layers import Prop
from .sdf import Bulge, RoundCone, Slab

THIN = 1e-4  # radius of a thin part before the mesher thickens it to what the grid resolves
EYE_VOXELS = 2.2  # eyeballs are meshed at least this many voxels in radius, so they stay round


def horns(body: Body, rng, head: int, centre, offset, direction, length: float, radius: float) -> None:
    """A pair of horns of 1-3 joints and an end, from `centre + offset` along `direction` (both
    given for the left side, mirrored about `centre`), straight or curling (a ram's horn)."""
    segments = int(rng.integers(1, 4))
    curl = rng.uniform(-200, 200) if rng.random() < 0.3 else rng.uniform(-40, 40)
    wiggle = rng.uniform(0, 8)
    with body.feature("horns"):
        for side in (1, -1):
            base = np.asarray(centre, float) + mirror(offset, side)
            points = curve_points(
                rng,
                base,
                mirror(direction, side),
                length,
                segments,
                curl * side,
                wiggle,
                axis=mirror([0, 0, 1], side),
            )
            names = chain_names(side_name(side, "horn"), segments + 1)
            body.chain(head, points, tapered(radius, radius * 0.25, segments + 1), names, connect=False)


def whiskers(body: Body, rng, owner: int, centre, offset, forward, length: float) -> None:
    """Three or four thin whiskers on each side of a snout, fanning out from `centre + offset`
    (left side, mirrored about `centre`) around `forward`; no joints of their own."""
    count = int(rng.integers(3, 5))
    with body.feature("whiskers"):
        for side in (1, -1):
            root = np.asarray(centre, float) + mirror(offset, side)
            for k in range(count):
                spread = unit(
                    mirror([1.0, 0.4 - 0.8 * k / (count - 1), 0.0], side) + forward * rng.uniform(-0.3, 0.6)
                )
                body.part(RoundCone(root, root + spread * length * rng.uniform(0.8, 1.2), THIN, THIN), owner)


def membrane_wing(
    body: Body,
    rng,
    parent: int,
    centre,
    root,
    side: int,
    span: float,
    radius: float,
    anchor,
    fingers: int,
    spread: float,
) -> None:
    """A bat's or a dragon's wing on `side`: an arm of root, elbow and wrist, `fingers` long
    fingers (a joint and an end each) fanning from the wrist, and a thin membrane between the
    fingers and back to `anchor` on the body. `root` and `anchor` are offsets from `centre`
    for the left side; `spread` goes from 0 (folded up along the back) to 1 (spread flat)."""
    out = unit([1, np.tan(np.deg2rad(rng.uniform(-20, 45))), -0.2])
    direction = unit((1 - spread) * np.array([0.3, 1.0, -0.6]) + spread * out)
    fold = (1 - spread) * rng.uniform(60, 120)
    arm = bent_points(np.asarray(root, float), direction, span * np.array([0.25, 0.3]), [0, 0, 1], [0, -fold])
    arm = np.asarray(centre, float) + arm * [side, 1, 1]
    anchor = np.asarray(centre, float) + mirror(anchor, side)
    with body.feature("wings"):
        names = [side_name(side, f"wing_{n}") for n in ("root", "elbow", "wrist")]
        joints = body.chain(parent, arm, radius * np.array([1.0, 0.8, 0.6]), names)
        wrist = arm[-1]
        back = unit(mirror([0.2, -0.6, -1.0], side))
        reach = unit(arm[-1] - arm[-2])
        tips = []
        for k in range(fingers):
            t = k / max(fingers - 1, 1)
            heading = unit((1 - t) * reach + t * back + rng.normal(0, 0.08, 3))
            length = span * rng.uniform(0.35, 0.55) * (1 - 0.3 * t)
            points = np.array([wrist + heading * length * 0.45, wrist + heading * length])
            names = [side_name(side, f"wing_finger_{k + 1}"), side_name(side, f"wing_finger_{k + 1}_end")]
            finger = body.chain(joints[-1], points, [radius * 0.35, radius * 0.2], names)
            tips.append((finger[0], points[-1]))
        for (owner, tip), (next_owner, following) in zip(tips, tips[1:]):  # each half follows its finger
            middle = (tip + following) / 2
            body.part(Slab(wrist, tip, middle, THIN), owner)
            body.part(Slab(wrist, middle, following, THIN), next_owner)
        body.part(Slab(wrist, tips[-1][1], anchor, THIN), joints[1])
        body.part(Slab(arm[0], wrist, anchor, THIN), joints[0])


def cape(body: Body, rng, parent: int, top, down, back, width: float, length: float) -> None:
    """A cape of 2-3 joints and an end hanging from `top` (the middle of its upper edge, on the
    back) along `down`, widening downwards; thin panels between the joints."""
    segments = int(rng.integers(2, 4))
    sway = rng.uniform(0.05, 0.3)
    heading = unit(down + back * sway)
    points = np.asarray(top, float) + np.outer(np.linspace(0, 1, segments + 1), heading) * length
    across = unit(np.cross(heading, back))
    widths = width * np.linspace(1.0, rng.uniform(1.1, 1.6), segments + 1)
    with body.feature("cape"):
        joints = body.chain(
            parent, points, np.full(segments + 1, THIN), chain_names("cape", segments + 1), connect=False
        )
        for k in range(segments):
            a, b = points[k], points[k + 1]
            top, bottom = across * widths[k], across * widths[k + 1]
            body.part(Slab(a - top, a + top, b + bottom, THIN), joints[k])
            body.part(Slab(a - top, b + bottom, b - bottom, THIN), joints[k])


def eyeballs(body: Body, head: int, centre, direction, radius: float) -> None:
    """A pair of separate eyeballs carried by joint `head`, bulging from the body where the ray
    from `centre` along `direction` leaves it (the left one; the right one mirrored about
    `centre`), clear of the smooth blend, so that no other part (an ear, a jaw) covers them and
    the cut back from the body takes only a cap off them."""
    balls = []
    for side in (1, -1):
        heading = unit(mirror(direction, side))
        surface = body.surface(range(len(body.names)), centre, heading) + heading * body.blend * 0.25
        balls.append(Bulge(surface, heading, radius))
    body.wear(Prop("eyeballs", head, tuple(balls), min_voxels=EYE_VOXELS))
