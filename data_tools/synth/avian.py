"""Flying animals: birds (70 %) and bats.

Birds: a tilted body, a long or short S-shaped neck, a head with a beak and sometimes a crest,
wings from folded to spread with feathered surfaces, legs with 2 to 4 toes, a fanned tail.
Bats: an upright body, big ears, membrane wings on 3 or 4 long thin fingers, short legs and
sometimes a tail with a membrane to the ankles. The pose names how far the wings are spread.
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
    plate,
    rotate,
    segment_ellipsoid,
    side_name,
    tapered,
    unit,
)
from .features import THIN, eyeballs, membrane_wing
from .sdf import Slab

BAT, CREST, EYEBALLS, BAT_TAIL = 0.3, 0.3, 0.3, 0.6
TOES = {2: 0.1, 3: 0.45, 4: 0.45}  # toes per foot


def avian(rng: np.random.Generator) -> Body:
    """A bird or a bat."""
    return bat(rng) if rng.random() < BAT else bird(rng)


def wing_pose(spread: float) -> str:
    return "wings_folded" if spread < 1 / 3 else "wings_half" if spread < 2 / 3 else "wings_spread"


def bird(rng: np.random.Generator) -> Body:
    """A random bird, 34 to 54 joints."""
    spread = rng.uniform(0, 1)  # 0 folded along the body, 1 spread out
    body = Body("bird", blend=rng.uniform(0.008, 0.02), pose=wing_pose(spread))
    length, leg = rng.uniform(0.22, 0.45), rng.uniform(0.1, 0.4)
    width = length * rng.uniform(0.22, 0.42)
    axis = rotate(Z, X, -rng.uniform(0, 45))  # the body tilts nose up
    pelvis = body.joint("pelvis", [0, leg, 0])
    points = body.positions[pelvis] + np.outer([0, 0.5, 0.9], axis) * length
    body.part(
        segment_ellipsoid(
            body.positions[pelvis] - axis * length * 0.3, body.positions[pelvis], width * 0.8, width * 0.85
        ),
        pelvis,
    )
    _, chest = body.trunk(
        pelvis,
        points,
        ["spine_1", "spine_2"],
        width * np.array([0.9, 1, 0.8]),
        width * np.array([0.95, 1.05, 0.85]),
    )
    segments = int(rng.integers(2, 6))
    neck = curve_points(
        rng,
        body.positions[chest] + axis * width * 0.5,
        rotate(Z, X, -rng.uniform(30, 85)),
        rng.uniform(0.08, 0.45),
        segments,
        rng.uniform(-70, 70),
        5,
    )
    neck_r = width * rng.uniform(0.25, 0.4)
    names = [f"neck_{i}" for i in range(1, segments + 1)] + ["head"]
    head = body.chain(chest, neck, tapered(neck_r, neck_r * 0.8, segments + 1), names)[-1]
    head_r = neck_r * rng.uniform(1.2, 1.7)
    beak = rotate(Z, X, rng.uniform(-20, 40))
    center = body.positions[head] + beak * head_r * 0.3
    body.part(
        segment_ellipsoid(
            center - beak * head_r * 0.5, center + beak * head_r * 0.5, head_r * 0.8, head_r * 0.9
        ),
        head,
    )
    tip = body.joint("head_end", center + beak * head_r * rng.uniform(1.6, 3.5), head)
    body.bone(head, tip, head_r * 0.45, head_r * 0.1)
    if rng.random() < CREST:
        with body.feature("crest"):
            top = center + Y * head_r * 0.7
            crest = top + unit(Y - beak * rng.uniform(0.3, 1.5)) * head_r * rng.uniform(1, 2.5)
            body.part(plate(top, crest, head_r * 0.4, X), head)
    counts = list(TOES)
    toes = int(counts[int(rng.choice(len(counts), p=list(TOES.values())))])  # per foot
    joints_per_toe = int(rng.integers(1, 3))
    for side in (1, -1):
        _wing(body, rng, chest, side, width, length, np.clip(spread + rng.normal(0, 0.08), 0, 1))
        _bird_leg(body, rng, pelvis, side, width, leg, toes, joints_per_toe)
    _bird_tail(body, rng, pelvis, axis, width, length)
    if rng.random() < EYEBALLS:
        eyeballs(body, head, center, [0.9, 0.3, 0.3], head_r * rng.uniform(0.2, 0.3))
    return body


def _wing(body: Body, rng, chest: int, side: int, width: float, length: float, spread: float) -> None:
    """Shoulder, elbow, wrist and tip, with a feathered flat surface behind every bone."""
    span = length * rng.uniform(0.6, 2.2)
    out = unit([1, np.tan(np.deg2rad(rng.uniform(-30, 50))), 0])
    direction = unit((1 - spread) * np.array([0.35, 0.1, -1]) + spread * out)
    fold = (1 - spread) * rng.uniform(120, 160)
    bends = [0, -fold, fold * rng.uniform(0.8, 1.0)]  # folded: forearm forward, hand back
    points = bent_points(
        [width * 0.8, width * 0.4, 0], direction, span * np.array([0.3, 0.35, 0.35]), Y, bends
    )
    points = body.positions[chest] + points * [side, 1, 1]
    names = [side_name(side, n) for n in ("shoulder", "elbow", "wrist", "wing_end")]
    joints = body.chain(chest, points, width * np.array([0.3, 0.22, 0.16, 0.1]), names)
    chords = span * np.array([0.3, 0.4, 0.5]) * rng.uniform(0.6, 1.2)
    trailing = unit(-Z - 0.3 * Y)  # feathers trail back (down the flank when folded)
    for joint, end, chord in zip(joints[:-1], joints[1:], chords):
        a, b = body.positions[joint], body.positions[end]
        bone = unit(b - a)
        back = unit(trailing - (trailing @ bone) * bone)
        shift = back * chord * 0.45
        body.part(plate(a + shift, b + shift, chord * 0.55, np.cross(bone, back)), joint)


def _bird_leg(
    body: Body, rng, pelvis: int, side: int, width: float, length: float, toes: int, joints_per_toe: int
) -> None:
    """Hip, knee (inside the body), ankle, foot and `toes` toes of `joints_per_toe` joints each:
    two or three forward, the fourth back."""
    bends = [-rng.uniform(20, 50), rng.uniform(50, 90), -rng.uniform(30, 60)]
    points = bent_points([width * 0.4, -width * 0.3, 0], -Y, length * np.array([0.35, 0.45, 0.35]), X, bends)
    points = body.positions[pelvis] + points * [side, 1, 1]
    radius = width * rng.uniform(0.1, 0.16)
    names = [side_name(side, n) for n in ("hip", "knee", "ankle", "foot")]
    foot = body.chain(pelvis, points, radius * np.array([1.6, 1.1, 0.8, 0.7]), names)[-1]
    for k in range(toes):
        yaw = (k - 1) * rng.uniform(25, 40) if k < 3 else 180 + rng.uniform(-20, 20)
        heading = unit(rotate(Z, Y, yaw * side) - Y * rng.uniform(0, 0.5))
        points = bent_points(
            body.positions[foot],
            heading,
            np.full(joints_per_toe + 1, length * 0.12 / (joints_per_toe + 1)),
            X,
            np.zeros(joints_per_toe + 1),
        )
        body.chain(
            foot,
            points[1:],
            np.full(joints_per_toe + 1, radius * 0.55),
            chain_names(side_name(side, f"toe_{k + 1}"), joints_per_toe + 1),
        )


def _bird_tail(body: Body, rng, pelvis: int, axis, width: float, length: float) -> None:
    """1-3 tail joints and an end, the last carrying a fan of tail feathers."""
    segments = int(rng.integers(2, 4))
    heading = rotate(-axis, X, rng.uniform(-30, 20))
    start = body.positions[pelvis] - axis * length * 0.25
    points = curve_points(
        rng, start, heading, length * rng.uniform(0.3, 0.8), segments, rng.uniform(-30, 30), 3
    )
    joints = body.chain(
        pelvis, points, tapered(width * 0.3, width * 0.15, segments + 1), chain_names("tail", segments + 1)
    )
    a, b = body.positions[joints[-2]], body.positions[joints[-1]]
    fan = width * rng.uniform(0.5, 1.2)
    body.part(plate(a, b, fan, np.cross(b - a, X)), joints[-2])


def bat(rng: np.random.Generator) -> Body:
    """A random bat, upright, its membrane wings from folded to spread: 30 to 46 joints."""
    spread = rng.uniform(0, 1)
    body = Body("bat", blend=rng.uniform(0.008, 0.02), pose=wing_pose(spread))
    length = rng.uniform(0.15, 0.3)
    width = length * rng.uniform(0.3, 0.45)
    pelvis = body.joint("pelvis", [0, 0, 0])
    axis = rotate(Y, X, rng.uniform(-20, 30))
    points = np.outer([0, 0.45, 0.9], axis) * length
    widths, depths = width * np.array([0.8, 1, 0.85]), width * np.array([0.85, 0.95, 0.8])
    _, chest = body.trunk(pelvis, points, ["spine_1", "spine_2"], widths, depths)
    head_r = width * rng.uniform(0.6, 0.9)
    up = unit(axis + rng.normal(0, 0.1, 3))
    points = body.positions[chest] + np.outer([0.15, 0.5, 1.8], up) * head_r
    _, head, _ = body.chain(chest, points, np.full(3, head_r * 0.4), ["neck", "head", "head_end"])
    centre = body.positions[head] + up * head_r * 0.3
    half = up * head_r * 0.5
    body.part(segment_ellipsoid(centre - half, centre + half, head_r * 0.8, head_r * 0.85, Z), head)
    snout = body.positions[head] + Z * head_r * rng.uniform(0.8, 1.3)
    body.part(segment_ellipsoid(centre, snout, head_r * 0.4, head_r * 0.35), head)
    with body.feature("ears"):
        for side in (1, -1):
            base = centre + mirror([0.45, 0.6, 0.0], side) * head_r
            ear = base + mirror(
                unit([rng.uniform(0.2, 0.8), 1, rng.uniform(-0.4, 0.2)]), side
            ) * head_r * rng.uniform(1, 2.2)
            names = [side_name(side, "ear"), side_name(side, "ear_end")]
            body.chain(head, np.array([base, ear]), [head_r * 0.3, head_r * 0.1], names, connect=False)
    fingers = int(rng.integers(3, 5))
    span = length * rng.uniform(1.5, 3)
    for side in (1, -1):
        membrane_wing(
            body,
            rng,
            chest,
            body.positions[chest],
            [width * 0.5, 0.0, 0.0],
            side,
            span,
            width * 0.12,
            [width * 0.5, -length * 0.9, 0.0],
            fingers,
            np.clip(spread + rng.normal(0, 0.08), 0, 1),
        )
    ankles = []
    for side in (1, -1):
        bends = [rng.uniform(-20, 20), rng.uniform(20, 60), -rng.uniform(40, 80)]
        lengths = length * np.array([0.4, 0.4, 0.2])
        leg = bent_points([width * 0.4, -width * 0.2, 0], unit([0.3, -1, -0.3]), lengths, X, bends)
        names = [side_name(side, n) for n in ("hip", "knee", "ankle", "foot_end")]
        radii = width * np.array([0.25, 0.18, 0.12, 0.1])
        joints = body.chain(pelvis, body.positions[pelvis] + leg * [side, 1, 1], radii, names)
        ankles.append(body.positions[joints[2]])
    if rng.random() < BAT_TAIL:
        segments = int(rng.integers(2, 5))
        points = curve_points(
            rng,
            body.positions[pelvis] - axis * width * 0.5,
            rotate(-axis, X, rng.uniform(-30, 10)),
            length * rng.uniform(0.5, 1.0),
            segments,
            rng.uniform(-40, 40),
            4,
        )
        radii = tapered(width * 0.15, width * 0.06, segments + 1)
        joints = body.chain(pelvis, points, radii, chain_names("tail", segments + 1))
        if rng.random() < 0.5:
            with body.feature("tail_membrane"):
                end = body.positions[joints[-1]]
                for ankle in ankles:
                    body.part(Slab(body.positions[joints[0]], end, ankle, THIN), joints[0])
    if rng.random() < EYEBALLS:
        eyeballs(body, head, centre, [0.5, 0.2, 0.8], head_r * rng.uniform(0.15, 0.25))
    return body
