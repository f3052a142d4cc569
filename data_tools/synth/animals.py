"""Quadrupeds (mammals and reptiles on four legs) and birds.

Quadrupeds: a spine from the pelvis to the chest, a neck and a head with an optional jaw and ears
or horns, four legs posed as in a walk (plantigrade to hoofed by their angles), often a tail.
Birds: a tilted body, a long or short S-shaped neck, a head with a beak, wings from folded to
spread with feathered surfaces, legs with 3 or 4 toes and a fanned tail.
"""
from __future__ import annotations

import numpy as np

from .bodies import X, Y, Z, Body, bent_points, chain_names, curve_points, mirror, plate, rotate, segment_ellipsoid, side_name, tapered, unit


def quadruped(rng: np.random.Generator) -> Body:
    """A random four-legged animal, 26 to 48 joints."""
    body = Body("quadruped", blend=rng.uniform(0.01, 0.03))
    length, leg = rng.uniform(0.45, 0.75), rng.uniform(0.25, 0.6)
    width = rng.uniform(0.06, 0.13)
    height = width * rng.uniform(1.0, 1.4)
    pelvis = body.joint("pelvis", [0, leg, -length / 2])
    count = int(rng.integers(2, 6))
    points = bent_points(body.positions[pelvis], Z, np.full(count, length / count), X, rng.uniform(-8, 8, count))
    belly = 1 + rng.uniform(0, 0.35) * np.sin(np.linspace(0, np.pi, count + 1))
    spine = body.trunk(pelvis, points, [f"spine_{i}" for i in range(1, count + 1)], width * belly, height * belly)
    chest = spine[-1]
    _neck_and_head(body, rng, chest, width)
    for side in (1, -1):
        hip = body.positions[pelvis] + mirror([width * 0.6, -height * 0.3, 0], side)
        _leg(body, rng, pelvis, hip, side, "hind", leg, width * rng.uniform(0.35, 0.5))
        shoulder = body.positions[chest] + mirror([width * 0.6, -height * 0.4, 0], side)
        _leg(body, rng, chest, shoulder, side, "front", leg, width * rng.uniform(0.3, 0.45))
    if rng.random() < 0.85:
        segments = int(rng.integers(2, 11))
        start = body.positions[pelvis] - Z * width * 0.5
        heading = rotate(-Z, X, rng.uniform(-50, 40))
        points = curve_points(rng, start, heading, rng.uniform(0.1, 0.6), segments, rng.uniform(-120, 120), 5)
        body.chain(pelvis, points, tapered(width * 0.35, width * 0.12, segments + 1), chain_names("tail", segments + 1))
    return body


def _neck_and_head(body: Body, rng, chest: int, width: float) -> None:
    """Neck of 1-3 joints rising from the chest, a head with a snout, optional jaw and ears."""
    segments = int(rng.integers(1, 4))
    start = body.positions[chest] + Z * width * 0.3
    rise = rotate(Z, X, -rng.uniform(15, 70))
    points = curve_points(rng, start, rise, rng.uniform(0.12, 0.35), segments, rng.uniform(-30, 30), 4)
    names = [f"neck_{i}" for i in range(1, segments + 1)] + ["head"]
    neck_r = width * rng.uniform(0.4, 0.6)
    head = body.chain(chest, points, tapered(neck_r, neck_r * 0.8, segments + 1), names)[-1]
    snout = rotate(Z, X, rng.uniform(-10, 40))
    size = rng.uniform(0.12, 0.25)
    base = body.positions[head]
    tip = body.joint("head_end", base + snout * size, head)
    head_w, head_h = neck_r * rng.uniform(0.9, 1.4), neck_r * rng.uniform(0.9, 1.3)
    body.lump(head, tip, head_w, head_h, start=base - snout * size * 0.2)
    if rng.random() < 0.5:
        jaw = body.joint("jaw", base - Y * head_h * 0.3, head)
        drop = rotate(snout, X, rng.uniform(0, 25))
        end = body.joint("jaw_end", body.positions[jaw] + drop * size * 0.85, jaw)
        body.lump(jaw, end, head_w * 0.7, head_h * 0.35)
    if rng.random() < 0.6:
        kind = "ear" if rng.random() < 0.7 else "horn"
        for side in (1, -1):
            root = base + mirror([head_w * 0.5, head_h * 0.6, -size * 0.05], side)
            tip_dir = mirror(unit([rng.uniform(0.2, 1), 1, rng.uniform(-1, 0.3)]), side)
            ends = np.array([root, root + tip_dir * size * rng.uniform(0.3, 0.8)])
            body.chain(head, ends, [head_h * 0.3, head_h * 0.1], [side_name(side, kind), side_name(side, f"{kind}_end")], connect=False)


def _leg(body: Body, rng, parent: int, top, side: int, kind: str, length: float, radius: float) -> None:
    """One leg of four joints and an end, from `top` down to the ground, swung as in a walk.

    Hind legs bend forward at the knee and back at the hock; front legs the other way round.
    """
    swing = rng.uniform(-25, 25)
    sign = 1 if kind == "hind" else -1
    # angles about x, negative turns a downward segment forward
    bends = [-sign * rng.uniform(10, 35) + swing, sign * rng.uniform(30, 70), -sign * rng.uniform(20, 50)]
    fractions = np.array([rng.uniform(0.3, 0.45), rng.uniform(0.3, 0.4), rng.uniform(0.15, 0.3)])
    heading = rotate(-Y, Z, rng.uniform(0, 10))  # splayed a little outwards
    points = bent_points(np.zeros(3), heading, length * fractions / fractions.sum(), X, bends)
    toe = points[-1] + rotate(Z, X, rng.uniform(0, 60)) * length * 0.1
    points = np.vstack([points, toe])
    points = np.asarray(top) + points * [side, 1, 1]
    upper = ("hip", "knee", "hock") if kind == "hind" else ("shoulder", "elbow", "wrist")
    names = [side_name(side, n) for n in upper] + [side_name(side, f"{kind}_foot"), side_name(side, f"{kind}_toe_end")]
    body.chain(parent, points, radius * np.array([1, 0.75, 0.55, 0.5, 0.45]), names)


def avian(rng: np.random.Generator) -> Body:
    """A random bird, 38 to 54 joints."""
    body = Body("bird", blend=rng.uniform(0.008, 0.02))
    length, leg = rng.uniform(0.25, 0.4), rng.uniform(0.12, 0.35)
    width = length * rng.uniform(0.25, 0.4)
    axis = rotate(Z, X, -rng.uniform(0, 45))  # the body tilts nose up
    pelvis = body.joint("pelvis", [0, leg, 0])
    points = body.positions[pelvis] + np.outer([0, 0.5, 0.9], axis) * length
    body.part(segment_ellipsoid(body.positions[pelvis] - axis * length * 0.3, body.positions[pelvis], width * 0.8, width * 0.85), pelvis)
    _, chest = body.trunk(pelvis, points, ["spine_1", "spine_2"], width * np.array([0.9, 1, 0.8]), width * np.array([0.95, 1.05, 0.85]))
    segments = int(rng.integers(2, 6))
    neck = curve_points(rng, body.positions[chest] + axis * width * 0.5, rotate(Z, X, -rng.uniform(30, 85)), rng.uniform(0.08, 0.45), segments, rng.uniform(-70, 70), 5)
    neck_r = width * rng.uniform(0.25, 0.4)
    names = [f"neck_{i}" for i in range(1, segments + 1)] + ["head"]
    head = body.chain(chest, neck, tapered(neck_r, neck_r * 0.8, segments + 1), names)[-1]
    head_r = neck_r * rng.uniform(1.2, 1.7)
    beak = rotate(Z, X, rng.uniform(-20, 40))
    center = body.positions[head] + beak * head_r * 0.3
    body.part(segment_ellipsoid(center - beak * head_r * 0.5, center + beak * head_r * 0.5, head_r * 0.8, head_r * 0.9), head)
    tip = body.joint("head_end", center + beak * head_r * rng.uniform(1.6, 3.5), head)
    body.bone(head, tip, head_r * 0.45, head_r * 0.1)
    toes = int(rng.integers(3, 5)), int(rng.integers(1, 3))  # toes per foot, joints per toe
    for side in (1, -1):
        _wing(body, rng, chest, side, width, length)
        _bird_leg(body, rng, pelvis, side, width, leg, *toes)
    _bird_tail(body, rng, pelvis, axis, width, length)
    return body


def _wing(body: Body, rng, chest: int, side: int, width: float, length: float) -> None:
    """Shoulder, elbow, wrist and tip, with a feathered flat surface behind every bone."""
    spread = rng.uniform(0, 1)  # 0 folded along the body, 1 spread out
    span = length * rng.uniform(0.8, 1.8)
    out = unit([1, np.tan(np.deg2rad(rng.uniform(-30, 50))), 0])
    direction = unit((1 - spread) * np.array([0.35, 0.1, -1]) + spread * out)
    fold = (1 - spread) * rng.uniform(120, 160)
    bends = [0, -fold, fold * rng.uniform(0.8, 1.0)]  # folded: forearm forward, hand back
    points = bent_points([width * 0.8, width * 0.4, 0], direction, span * np.array([0.3, 0.35, 0.35]), Y, bends)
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


def _bird_leg(body: Body, rng, pelvis: int, side: int, width: float, length: float, toes: int, joints_per_toe: int) -> None:
    """Hip, knee (inside the body), ankle, foot and `toes` toes of `joints_per_toe` joints each."""
    bends = [-rng.uniform(20, 50), rng.uniform(50, 90), -rng.uniform(30, 60)]
    points = bent_points([width * 0.4, -width * 0.3, 0], -Y, length * np.array([0.35, 0.45, 0.35]), X, bends)
    points = body.positions[pelvis] + points * [side, 1, 1]
    radius = width * rng.uniform(0.1, 0.16)
    names = [side_name(side, n) for n in ("hip", "knee", "ankle", "foot")]
    foot = body.chain(pelvis, points, radius * np.array([1.6, 1.1, 0.8, 0.7]), names)[-1]
    for k in range(toes):
        yaw = (k - 1) * rng.uniform(25, 40) if k < 3 else 180 + rng.uniform(-20, 20)
        heading = unit(rotate(Z, Y, yaw * side) - Y * rng.uniform(0, 0.5))
        points = bent_points(body.positions[foot], heading, np.full(joints_per_toe + 1, length * 0.12 / (joints_per_toe + 1)), X, np.zeros(joints_per_toe + 1))
        body.chain(foot, points[1:], np.full(joints_per_toe + 1, radius * 0.55), chain_names(side_name(side, f"toe_{k + 1}"), joints_per_toe + 1))


def _bird_tail(body: Body, rng, pelvis: int, axis, width: float, length: float) -> None:
    """1-3 tail joints and an end, the last carrying a fan of tail feathers."""
    segments = int(rng.integers(2, 4))
    heading = rotate(-axis, X, rng.uniform(-30, 20))
    start = body.positions[pelvis] - axis * length * 0.25
    points = curve_points(rng, start, heading, length * rng.uniform(0.3, 0.8), segments, rng.uniform(-30, 30), 3)
    joints = body.chain(pelvis, points, tapered(width * 0.3, width * 0.15, segments + 1), chain_names("tail", segments + 1))
    a, b = body.positions[joints[-2]], body.positions[joints[-1]]
    fan = width * rng.uniform(0.5, 1.2)
    body.part(plate(a, b, fan, np.cross(b - a, X)), joints[-2])
