"""Quadrupeds (mammals and reptiles on four legs): a spine from the pelvis to the chest, a neck
and a head with an optional jaw, ears, horns, whiskers and eyeballs, four legs posed standing,
walking, crouching or sitting, often a tail (thick or thin), sometimes a dragon's membrane
wings, a collar or a saddle.
"""

from __future__ import annotations

import numpy as np

from .bodies import (
    Body,
    X,
    Y,
    Z,
    bent_points,
    chain_names,
    curve_points,
    mirror,
    rotate,
    side_name,
    tapered,
    unit,
)
from .features import eyeballs, horns, membrane_wing, whiskers
from .outfits import collar_and_saddle

# quadruped poses: probability, and the scale of the leg bends and of the walking swing
QUADRUPED_POSES = {
    "stand": (0.3, 0.7, 0.2),
    "walk": (0.35, 1.0, 1.0),
    "crouch": (0.15, 1.5, 0.3),
    "sit": (0.2, 1.0, 0.2),
}
JAW, EARS, HORNS, WHISKERS, EYEBALLS, TAIL, THIN_TAIL, WINGS = 0.5, 0.55, 0.3, 0.25, 0.25, 0.85, 0.3, 0.12
COLLAR, SADDLE = 0.1, 0.1


def quadruped(rng: np.random.Generator) -> Body:
    """A random four-legged animal, 26 to 64 joints."""
    names = list(QUADRUPED_POSES)
    pose = names[int(rng.choice(len(names), p=[QUADRUPED_POSES[n][0] for n in names]))]
    _, bend, swing = QUADRUPED_POSES[pose]
    body = Body("quadruped", blend=rng.uniform(0.01, 0.03), pose=pose)
    length, leg = rng.uniform(0.35, 0.85), rng.uniform(0.15, 0.65)
    width = rng.uniform(0.05, 0.15)
    height = width * rng.uniform(1.0, 1.4)
    pitch = rng.uniform(25, 45) if pose == "sit" else rng.uniform(-5, 5)  # the chest rises when sitting
    pelvis = body.joint("pelvis", [0, leg, -length / 2])
    count = int(rng.integers(2, 6))
    heading = rotate(Z, X, -pitch)
    points = bent_points(
        body.positions[pelvis], heading, np.full(count, length / count), X, rng.uniform(-8, 8, count)
    )
    belly = 1 + rng.uniform(0, 0.35) * np.sin(np.linspace(0, np.pi, count + 1))
    spine = body.trunk(
        pelvis, points, [f"spine_{i}" for i in range(1, count + 1)], width * belly, height * belly
    )
    chest = spine[-1]
    neck = _neck_and_head(body, rng, chest, width)
    rise = body.positions[chest][1] - body.positions[pelvis][1]
    for side in (1, -1):
        hip = body.positions[pelvis] + mirror([width * 0.6, -height * 0.3, 0], side)
        bends = (
            None if pose != "sit" else [-rng.uniform(55, 80), rng.uniform(120, 150), -rng.uniform(130, 160)]
        )
        _leg(body, rng, pelvis, hip, side, "hind", leg, width * rng.uniform(0.35, 0.5), bend, swing, bends)
        shoulder = body.positions[chest] + mirror([width * 0.6, -height * 0.4, 0], side)
        _leg(
            body,
            rng,
            chest,
            shoulder,
            side,
            "front",
            leg + max(rise, 0),
            width * rng.uniform(0.3, 0.45),
            bend,
            swing,
        )
    if rng.random() < WINGS and body.room() >= 17:
        span, spread = length * rng.uniform(0.8, 1.6), rng.uniform(0, 1)
        root = np.array([width * 0.4, height * 0.5, 0.0])
        for side in (1, -1):
            membrane_wing(
                body,
                rng,
                chest,
                body.positions[chest],
                root,
                side,
                span,
                width * 0.2,
                [width * 0.5, height * 0.4, -length * 0.45],
                2,
                np.clip(spread + rng.normal(0, 0.1), 0, 1),
            )
    if rng.random() < TAIL:
        segments = min(int(rng.integers(2, 11)), body.room() - 1)
        thin = rng.random() < THIN_TAIL
        start = body.positions[pelvis] - Z * width * 0.5
        heading = rotate(-Z, X, rng.uniform(-50, 40))
        points = curve_points(rng, start, heading, rng.uniform(0.1, 0.6), segments, rng.uniform(-120, 120), 5)
        radii = width * (tapered(0.15, 0.05, segments + 1) if thin else tapered(0.35, 0.12, segments + 1))
        with body.feature("thin_tail" if thin else "tail"):
            body.chain(pelvis, points, radii, chain_names("tail", segments + 1))
    collar_and_saddle(body, rng, neck, spine, COLLAR, SADDLE)
    return body


def _neck_and_head(body: Body, rng, chest: int, width: float) -> int:
    """Neck of 1-3 joints rising from the chest, a head with a snout; an optional jaw, ears,
    horns, whiskers and eyeballs. Returns the first neck joint."""
    segments = int(rng.integers(1, 4))
    start = body.positions[chest] + Z * width * 0.3
    rise = rotate(Z, X, -rng.uniform(15, 70))
    points = curve_points(rng, start, rise, rng.uniform(0.1, 0.5), segments, rng.uniform(-30, 30), 4)
    names = [f"neck_{i}" for i in range(1, segments + 1)] + ["head"]
    neck_r = width * rng.uniform(0.4, 0.6)
    joints = body.chain(chest, points, tapered(neck_r, neck_r * 0.8, segments + 1), names)
    head = joints[-1]
    snout = rotate(Z, X, rng.uniform(-10, 40))
    size = rng.uniform(0.12, 0.25)
    base = body.positions[head]
    tip = body.joint("head_end", base + snout * size, head)
    head_w, head_h = neck_r * rng.uniform(0.9, 1.4), neck_r * rng.uniform(0.9, 1.3)
    body.lump(head, tip, head_w, head_h, start=base - snout * size * 0.2)
    if rng.random() < JAW:
        jaw = body.joint("jaw", base - Y * head_h * 0.3, head)
        drop = rotate(snout, X, rng.uniform(0, 25))
        end = body.joint("jaw_end", body.positions[jaw] + drop * size * 0.85, jaw)
        body.lump(jaw, end, head_w * 0.7, head_h * 0.35)
    if rng.random() < EARS:
        with body.feature("ears"):
            for side in (1, -1):
                root = base + mirror([head_w * 0.5, head_h * 0.6, -size * 0.05], side)
                tip_dir = mirror(unit([rng.uniform(0.2, 1), 1, rng.uniform(-1, 0.3)]), side)
                ends = np.array([root, root + tip_dir * size * rng.uniform(0.3, 0.8)])
                body.chain(
                    head,
                    ends,
                    [head_h * 0.3, head_h * 0.1],
                    [side_name(side, "ear"), side_name(side, "ear_end")],
                    connect=False,
                )
    if rng.random() < HORNS:
        direction = unit([rng.uniform(0.2, 1), rng.uniform(0.3, 1), rng.uniform(-1, 0.5)])
        offset = [head_w * 0.35, head_h * 0.7, size * 0.1]
        horns(body, rng, head, base, offset, direction, size * rng.uniform(0.4, 1.5), head_h * 0.25)
    if rng.random() < WHISKERS:
        whiskers(
            body,
            rng,
            head,
            base + snout * size * 0.8,
            [head_w * 0.5, 0, 0],
            snout,
            size * rng.uniform(0.4, 0.9),
        )
    if rng.random() < EYEBALLS:
        eyeballs(body, head, base + snout * size * 0.25, [0.7, 0.6, 0.3], head_h * rng.uniform(0.2, 0.35))
    return joints[0]


def _leg(
    body: Body,
    rng,
    parent: int,
    top,
    side: int,
    kind: str,
    length: float,
    radius: float,
    bend: float,
    swing: float,
    bends=None,
) -> None:
    """One leg of four joints and an end, from `top` down to the ground, swung as in a walk.

    Hind legs bend forward at the knee and back at the hock; front legs the other way round.
    `bend` and `swing` scale the bends and the swing; `bends` (degrees) replaces them.
    """
    sign = 1 if kind == "hind" else -1
    if bends is None:
        forward = rng.uniform(-25, 25) * swing
        # angles about x, negative turns a downward segment forward
        bends = (
            np.array([-sign * rng.uniform(10, 35), sign * rng.uniform(30, 70), -sign * rng.uniform(20, 50)])
            * bend
        )
        bends[0] += forward
    fractions = np.array([rng.uniform(0.3, 0.45), rng.uniform(0.3, 0.4), rng.uniform(0.15, 0.3)])
    heading = rotate(-Y, Z, rng.uniform(0, 10))  # splayed a little outwards
    points = bent_points(np.zeros(3), heading, length * fractions / fractions.sum(), X, bends)
    toe = points[-1] + rotate(Z, X, rng.uniform(0, 60)) * length * 0.1
    points = np.vstack([points, toe])
    points = np.asarray(top) + points * [side, 1, 1]
    upper = ("hip", "knee", "hock") if kind == "hind" else ("shoulder", "elbow", "wrist")
    names = [side_name(side, n) for n in upper] + [
        side_name(side, f"{kind}_foot"),
        side_name(side, f"{kind}_toe_end"),
    ]
    body.chain(parent, points, radius * np.array([1, 0.75, 0.55, 0.5, 0.45]), names)
