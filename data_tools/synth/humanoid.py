"""Humanoids and other bipeds: a spine, a neck and head, two arms with mitten hands or fingers,
two legs with feet, and sometimes ears and a tail.

Proportions range from stocky to slender and from realistic to big-headed; the rest pose ranges
from a T-pose to arms well down (A-pose and beyond), with bent elbows and knees and a leaning
spine, each side posed on its own.
"""
from __future__ import annotations

import numpy as np

from .bodies import X, Y, Z, Body, bent_points, chain_names, curve_points, mirror, rotate, segment_ellipsoid, side_name, tapered, unit

FINGERS = ("thumb", "index", "middle", "ring", "pinky")


def humanoid(rng: np.random.Generator) -> Body:
    """A random biped, 21 to 64 joints."""
    body = Body("humanoid", blend=rng.uniform(0.01, 0.03))
    bulk = rng.uniform(0.75, 1.35)
    leg, torso = rng.uniform(0.38, 0.52), rng.uniform(0.24, 0.34)
    hip_w, shoulder_w = rng.uniform(0.05, 0.09) * bulk, rng.uniform(0.11, 0.19)
    thigh_r, arm_r = rng.uniform(0.045, 0.065) * bulk, rng.uniform(0.03, 0.045) * bulk

    # the skeleton's layout is symmetric (both sides have toes and clavicles, or neither)
    toes, clavicles = rng.random() < 0.6, rng.random() < 0.7

    pelvis = body.joint("pelvis", [0, leg, 0])
    chest, neck = _torso(body, rng, pelvis, torso, hip_w + thigh_r, shoulder_w)
    head, head_center, head_r = _head(body, rng, neck, arm_r)
    for side in (1, -1):
        _leg(body, rng, pelvis, side, hip_w, thigh_r, leg, toes)
    wrists = [_arm(body, rng, chest, neck, side, shoulder_w, arm_r, clavicles) for side in (1, -1)]
    if rng.random() < 0.25:
        _tail(body, rng, pelvis, thigh_r)
    if rng.random() < 0.2:
        _ears(body, rng, head, head_center, head_r)
    _hands(body, rng, wrists, arm_r)
    return body


def _torso(body: Body, rng, pelvis: int, height: float, hip_w: float, shoulder_w: float) -> tuple[int, int]:
    """Spine joints from the pelvis up to the base of the neck; returns (top spine joint, neck)."""
    count = int(rng.integers(1, 5))
    lean = rng.uniform(-15, 15)
    lengths = np.full(count + 1, height / (count + 1))
    points = bent_points(body.positions[pelvis], Y, lengths, X, np.full(count + 1, lean / (count + 1)))
    widths = tapered(hip_w, shoulder_w * 0.8, count + 2)
    depth = rng.uniform(0.55, 0.8)
    names = [f"spine_{i}" for i in range(1, count + 1)] + ["neck"]
    joints = body.trunk(pelvis, points, names, widths, widths * depth)
    return joints[-2], joints[-1]


def _head(body: Body, rng, neck: int, neck_r: float) -> tuple[int, np.ndarray, float]:
    """Optional upper neck, the head and its end joint; returns the head, its centre, radius."""
    radius = rng.uniform(0.055, 0.12)
    up = unit(Y + rng.normal(0, 0.15, 3))
    length = rng.uniform(0.03, 0.08)
    base = body.positions[neck]
    points = [base + up * length / 2] if rng.random() < 0.4 else []
    points += [base + up * length, base + up * (length + 1.7 * radius)]
    names = (["neck_2"] if len(points) == 3 else []) + ["head", "head_end"]
    joints = body.chain(neck, np.array(points), np.full(len(points), neck_r), names)
    head = joints[-2]
    center = body.positions[head] + up * radius * 0.9
    body.part(segment_ellipsoid(center - up * radius * 0.55, center + up * radius * 0.55, radius * 0.85, radius * 0.95, Z), head)
    return head, center, radius


def _arm(body: Body, rng, chest: int, neck: int, side: int, shoulder_w: float, radius: float, clavicle: bool) -> int:
    """A clavicle (if asked), shoulder, elbow and wrist of one side; returns the wrist."""
    top = body.positions[neck]
    parent = chest
    if clavicle:
        parent = body.joint(side_name(side, "clavicle"), top + mirror([0.025, -0.03, 0.01], side), chest)
    abduction, flex, elbow = rng.uniform(0, 60), rng.uniform(-25, 35), rng.uniform(0, 60)
    direction = rotate(rotate(X, Z, -abduction), Y, -flex)  # left arm: out, down, forward
    lengths = rng.uniform(0.14, 0.2), rng.uniform(0.12, 0.18)
    points = bent_points([shoulder_w, -0.03, 0], direction, lengths, np.cross(direction, Z), [0, elbow])
    points = top + np.array([mirror(p, side) for p in points])
    names = [side_name(side, n) for n in ("shoulder", "elbow", "wrist")]
    return body.chain(parent, points, [radius * 1.1, radius * 0.85, radius * 0.7], names)[-1]


def _leg(body: Body, rng, pelvis: int, side: int, hip_w: float, radius: float, length: float, toe: bool) -> None:
    """Hip, knee, ankle and foot (with a toe joint if asked) of one side."""
    abduction, flex, knee = rng.uniform(0, 18), rng.uniform(-25, 30), rng.uniform(0, 45)
    direction = rotate(rotate(-Y, Z, abduction), X, -flex)
    thigh = length * rng.uniform(0.45, 0.55)
    points = bent_points([hip_w, -0.04, 0], direction, [thigh, length - thigh - 0.05], X, [0, knee])
    _, _, ankle = body.chain(pelvis, body.positions[pelvis] + points * [side, 1, 1], [radius, radius * 0.8, radius * 0.55],
                               [side_name(side, n) for n in ("hip", "knee", "ankle")])
    foot = rng.uniform(0.08, 0.13)
    heading = rotate(Z, X, rng.uniform(-5, 25))
    start = body.positions[ankle]
    if toe:
        points = [start + heading * foot * 0.7, start + heading * foot]
        names = [side_name(side, "toe"), side_name(side, "toe_end")]
    else:
        points, names = [start + heading * foot], [side_name(side, "foot_end")]
    toe = body.chain(ankle, np.array(points), np.full(len(points), radius * 0.4), names, connect=False)[0]
    body.lump(ankle, toe, radius * 0.55, radius * 0.4)


def _tail(body: Body, rng, pelvis: int, radius: float) -> None:
    count = int(rng.integers(3, 9))
    start = body.positions[pelvis] + [0, -0.02, -radius]
    points = curve_points(rng, start, rotate(-Z, X, rng.uniform(-30, 40)), rng.uniform(0.2, 0.5), count, rng.uniform(-90, 90), 6)
    body.chain(pelvis, points, tapered(radius * 0.7, radius * 0.25, count + 1), chain_names("tail", count + 1))


def _ears(body: Body, rng, head: int, center: np.ndarray, radius: float) -> None:
    for side in (1, -1):
        base = center + mirror([0.7 * radius, 0.4 * radius, 0.0], side)
        tip = base + mirror(unit([1, rng.uniform(0.5, 3), rng.uniform(-1, 0.5)]), side) * radius * rng.uniform(0.6, 1.4)
        names = [side_name(side, "ear"), side_name(side, "ear_end")]
        body.chain(head, np.array([base, tip]), [0.25 * radius, 0.08 * radius], names, connect=False)


def _hands(body: Body, rng, wrists: list[int], arm_r: float) -> None:
    """Mitten hands, or 3 to 5 fingers of 2 or 3 joints each when the joint budget allows."""
    fingers, phalanges = int(rng.choice([0, 3, 4, 5], p=[0.3, 0.15, 0.15, 0.4])), int(rng.integers(2, 4))
    while fingers and 2 * fingers * (phalanges + 1) > body.room():
        fingers, phalanges = (fingers, phalanges - 1) if phalanges > 2 else (fingers - 1 if fingers > 3 else 0, 3)
    for wrist in wrists:
        side = 1 if body.names[wrist].startswith("l_") else -1
        parent = body.parents[wrist]
        direction = unit(body.positions[wrist] - body.positions[parent])
        palm_up = unit(Y - direction * (Y @ direction))
        front = unit(np.cross(direction, palm_up)) * side  # towards the thumb
        length = rng.uniform(0.07, 0.1)
        start = body.positions[wrist]
        if not fingers:
            end = body.joint(side_name(side, "hand_end"), start + direction * length, wrist)
            body.lump(wrist, end, arm_r * 0.9, arm_r * 0.45, palm_up)
            continue
        palm_end = start + direction * length * 0.5
        body.part(segment_ellipsoid(start, palm_end, arm_r * 0.9, arm_r * 0.45, palm_up), wrist)
        names = FINGERS if fingers == 5 else FINGERS[1 : fingers + 1]
        for k, name in enumerate(names):
            offset = np.linspace(0.7, -0.7, len(names))[k] * arm_r
            base = palm_end + front * offset
            heading = rotate(direction, palm_up, 8 * offset / arm_r)
            if name == "thumb":
                base, heading = start + direction * length * 0.2 + front * arm_r * 0.8, unit(direction + front)
            seg = length * rng.uniform(0.5, 0.65) / phalanges
            curl = rng.uniform(0, 25)
            points = bent_points(base, heading, np.full(phalanges, seg), -front * side, np.full(phalanges, curl))
            body.chain(wrist, points, np.full(phalanges + 1, arm_r * 0.28), chain_names(side_name(side, name), phalanges + 1), connect=False)
