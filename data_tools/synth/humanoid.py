"""Humanoids and other bipeds: a spine, a neck and head, two arms (sometimes four) with mitten
hands or 2-5 fingers, two legs with feet, and sometimes a tail, ears, horns, wings or a cape;
often clothes and accessories (see `outfits`).

Proportions range from stocky to slender, short- to long-legged and realistic to big-headed.
The rest pose is one of the POSES: a T-pose, an A-pose, arms down, a relaxed stance (each side
posed on its own), a bent spine, a crouch or sitting, with bent elbows and knees.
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
from .features import cape, eyeballs, horns, membrane_wing
from .outfits import dress

FINGERS = ("thumb", "index", "middle", "ring", "pinky")
# pose: probability, and degree ranges of arm abduction (0 is a T-pose, 90 arms down), arm
# flexion (forward), elbow bend, hip flexion (forward), knee bend and forward lean of the spine
POSES = {
    "t_pose": (0.15, (0, 10), (-5, 5), (0, 10), (-5, 5), (0, 10), (-5, 5)),
    "a_pose": (0.25, (30, 50), (-5, 15), (0, 25), (-5, 10), (0, 15), (-8, 8)),
    "arms_down": (0.15, (68, 82), (-10, 20), (0, 35), (-10, 15), (0, 20), (-10, 10)),
    "relaxed": (0.20, (0, 70), (-25, 40), (0, 70), (-25, 30), (0, 45), (-15, 15)),
    "bent_spine": (0.08, (30, 75), (-10, 40), (0, 60), (-10, 20), (0, 30), (25, 55)),
    "crouch": (0.09, (30, 75), (0, 60), (10, 80), (60, 110), (90, 140), (10, 35)),
    "sit": (0.08, (40, 80), (-10, 40), (20, 90), (75, 100), (75, 100), (-10, 15)),
}
TAIL, EARS, HORNS, WINGS, CAPE, FOUR_ARMS, EYEBALLS = 0.25, 0.2, 0.12, 0.08, 0.1, 0.05, 0.15
DIGITS = {0: 0.25, 2: 0.05, 3: 0.15, 4: 0.15, 5: 0.4}  # fingers per hand (0: mittens)


def humanoid(rng: np.random.Generator) -> Body:
    """A random biped, 21 to 64 joints."""
    names = list(POSES)
    pose = names[int(rng.choice(len(names), p=[POSES[n][0] for n in names]))]
    ranges = POSES[pose][1:]
    body = Body("humanoid", blend=rng.uniform(0.01, 0.03), pose=pose)
    bulk = rng.uniform(0.65, 1.5)
    leg, torso = rng.uniform(0.3, 0.58), rng.uniform(0.22, 0.36)
    hip_w, shoulder_w = rng.uniform(0.05, 0.09) * bulk, rng.uniform(0.1, 0.21)
    limbs = rng.uniform(0.6, 1.2) * bulk  # limb thickness: skinny to brawny
    thigh_r, arm_r = rng.uniform(0.045, 0.065) * limbs, rng.uniform(0.03, 0.045) * limbs
    arm_length = rng.uniform(0.8, 1.25)

    # the skeleton's layout is symmetric (both sides have toes and clavicles, or neither)
    toes, clavicles = rng.random() < 0.6, rng.random() < 0.7

    pelvis = body.joint("pelvis", [0, leg, 0])
    spine, neck = _torso(body, rng, pelvis, torso, hip_w + thigh_r, shoulder_w, bulk, ranges[5])
    head, head_center, head_r, up = _head(body, rng, neck, arm_r)
    for side in (1, -1):
        _leg(
            body,
            rng,
            pelvis,
            side,
            hip_w,
            thigh_r,
            leg,
            toes,
            ranges[3:5],
            spread=25 if pose == "sit" else 18,
        )
    wrists = [
        _arm(body, rng, spine[-1], neck, side, shoulder_w, arm_r, arm_length, clavicles, ranges[:3])
        for side in (1, -1)
    ]
    mittens = []
    if rng.random() < FOUR_ARMS and len(spine) >= 2:
        with body.feature("four_arms"):
            for side in (1, -1):
                lower = spine[-2]
                mittens.append(
                    _arm(
                        body,
                        rng,
                        lower,
                        lower,
                        side,
                        shoulder_w * 0.9,
                        arm_r * 0.9,
                        arm_length * 0.9,
                        False,
                        ranges[:3],
                        "_2",
                    )
                )
    if rng.random() < TAIL and body.room() > 12:
        _tail(body, rng, pelvis, thigh_r)
    if rng.random() < EARS:
        _ears(body, rng, head, head_center, head_r)
    if rng.random() < HORNS and body.room() > 12:
        horns(
            body,
            rng,
            head,
            head_center,
            np.array([0.45 * head_r, 0.0, 0.0]) + up * 0.7 * head_r,
            unit(up + X * rng.uniform(0.2, 1.0) + Z * rng.uniform(-0.5, 0.3)),
            head_r * rng.uniform(0.6, 1.6),
            head_r * rng.uniform(0.12, 0.25),
        )
    if rng.random() < WINGS and body.room() > 18:
        _wings(body, rng, spine[-1], neck, shoulder_w, arm_r)
    if rng.random() < CAPE and body.room() > 8:
        top = body.positions[neck] - Z * shoulder_w * 0.45 - Y * 0.02
        cape(
            body,
            rng,
            spine[-1],
            top,
            -Y,
            -Z,
            shoulder_w * rng.uniform(0.7, 1.0),
            torso + leg * rng.uniform(0.3, 0.9),
        )
    for wrist in mittens:
        _mitten(body, rng, wrist, arm_r * 0.9, "hand_2_end")
    _hands(body, rng, wrists, arm_r)
    if rng.random() < EYEBALLS:
        eyeballs(body, head, head_center, [0.4, 0.1, 1.0], head_r * rng.uniform(0.15, 0.25))
    dress(body, rng, pose not in ("crouch", "sit"), head_center, head_r, up, hip_w + thigh_r)
    return body


def _torso(
    body: Body,
    rng,
    pelvis: int,
    height: float,
    hip_w: float,
    shoulder_w: float,
    bulk: float,
    lean: tuple[float, float],
) -> tuple[list[int], int]:
    """Spine joints from the pelvis up to the base of the neck, bent forward by the pose and
    sideways a little, with a belly on heavy bodies; returns (spine joints, neck)."""
    count = int(rng.integers(1, 5))
    bend = rng.uniform(*lean)
    lengths = np.full(count + 1, height / (count + 1))
    up = rotate(Y, Z, rng.uniform(-8, 8))  # a little sideways too
    points = bent_points(body.positions[pelvis], up, lengths, X, np.full(count + 1, bend / (count + 1)))
    belly = 1 + max(bulk - 1, 0) * rng.uniform(0, 0.5) * np.sin(np.linspace(0, np.pi, count + 2))
    widths = tapered(hip_w, shoulder_w * 0.8, count + 2) * belly
    depth = rng.uniform(0.55, 0.8)
    names = [f"spine_{i}" for i in range(1, count + 1)] + ["neck"]
    joints = body.trunk(pelvis, points, names, widths, widths * depth)
    return joints[:-1], joints[-1]


def _head(body: Body, rng, neck: int, neck_r: float) -> tuple[int, np.ndarray, float, np.ndarray]:
    """Optional upper neck, the head and its end joint; returns the head, its centre, radius
    and up direction."""
    radius = rng.uniform(0.05, 0.15)
    up = unit(Y + rng.normal(0, 0.15, 3))
    length = rng.uniform(0.03, 0.08)
    base = body.positions[neck]
    points = [base + up * length / 2] if rng.random() < 0.4 else []
    points += [base + up * length, base + up * (length + 1.7 * radius)]
    names = (["neck_2"] if len(points) == 3 else []) + ["head", "head_end"]
    joints = body.chain(neck, np.array(points), np.full(len(points), neck_r), names)
    head = joints[-2]
    center = body.positions[head] + up * radius * 0.9
    body.part(
        segment_ellipsoid(
            center - up * radius * 0.55, center + up * radius * 0.55, radius * 0.85, radius * 0.95, Z
        ),
        head,
    )
    return head, center, radius, up


def _arm(
    body: Body,
    rng,
    chest: int,
    top_joint: int,
    side: int,
    shoulder_w: float,
    radius: float,
    length: float,
    clavicle: bool,
    ranges,
    suffix: str = "",
) -> int:
    """A clavicle (if asked), shoulder, elbow and wrist of one side below `top_joint`; returns
    the wrist. `ranges` bound the abduction, flexion and elbow bend in degrees."""
    top = body.positions[top_joint]
    parent = chest
    if clavicle:
        parent = body.joint(side_name(side, "clavicle"), top + mirror([0.025, -0.03, 0.01], side), chest)
    abduction, flex, elbow = (rng.uniform(*r) for r in ranges)
    direction = rotate(rotate(X, Z, -abduction), Y, -flex)  # left arm: out, down, forward
    lengths = rng.uniform(0.14, 0.2) * length, rng.uniform(0.12, 0.18) * length
    points = bent_points([shoulder_w, -0.03, 0], direction, lengths, np.cross(direction, Z), [0, elbow])
    points = top + np.array([mirror(p, side) for p in points])
    names = [side_name(side, n + suffix) for n in ("shoulder", "elbow", "wrist")]
    return body.chain(parent, points, [radius * 1.1, radius * 0.85, radius * 0.7], names)[-1]


def _leg(
    body: Body,
    rng,
    pelvis: int,
    side: int,
    hip_w: float,
    radius: float,
    length: float,
    toe: bool,
    ranges,
    spread: float,
) -> None:
    """Hip, knee, ankle and foot (with a toe joint if asked) of one side; `ranges` bound the
    hip flexion and the knee bend in degrees, `spread` the abduction."""
    abduction, flex, knee = rng.uniform(0, spread), rng.uniform(*ranges[0]), rng.uniform(*ranges[1])
    direction = rotate(rotate(-Y, Z, abduction), X, -flex)
    thigh = length * rng.uniform(0.45, 0.55)
    points = bent_points([hip_w, -0.04, 0], direction, [thigh, length - thigh - 0.05], X, [0, knee])
    _, _, ankle = body.chain(
        pelvis,
        body.positions[pelvis] + points * [side, 1, 1],
        [radius, radius * 0.8, radius * 0.55],
        [side_name(side, n) for n in ("hip", "knee", "ankle")],
    )
    foot = rng.uniform(0.07, 0.14)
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
    """A tail of 3-8 segments: thick at the root, or thin all along (40 %)."""
    count = int(rng.integers(3, 9))
    thin = rng.random() < 0.4
    start = body.positions[pelvis] + [0, -0.02, -radius]
    points = curve_points(
        rng, start, rotate(-Z, X, rng.uniform(-30, 40)), rng.uniform(0.2, 0.6), count, rng.uniform(-90, 90), 6
    )
    radii = (
        tapered(radius * 0.2, radius * 0.1, count + 1)
        if thin
        else tapered(radius * 0.7, radius * 0.25, count + 1)
    )
    with body.feature("thin_tail" if thin else "tail"):
        body.chain(pelvis, points, radii, chain_names("tail", count + 1))


def _ears(body: Body, rng, head: int, center: np.ndarray, radius: float) -> None:
    with body.feature("ears"):
        for side in (1, -1):
            base = center + mirror([0.7 * radius, 0.4 * radius, 0.0], side)
            tip = base + mirror(
                unit([1, rng.uniform(0.5, 3), rng.uniform(-1, 0.5)]), side
            ) * radius * rng.uniform(0.6, 1.4)
            names = [side_name(side, "ear"), side_name(side, "ear_end")]
            body.chain(head, np.array([base, tip]), [0.25 * radius, 0.08 * radius], names, connect=False)


def _wings(body: Body, rng, chest: int, neck: int, shoulder_w: float, arm_r: float) -> None:
    """Wings from the upper back: feathered (a wing of 3 joints and an end with flat feather
    surfaces) or membranes on two long fingers."""
    centre = body.positions[neck]
    root = np.array([shoulder_w * 0.3, -0.06, -shoulder_w * 0.35])
    span, spread = rng.uniform(0.35, 0.8), rng.uniform(0, 1)
    if rng.random() < 0.5:
        for side in (1, -1):
            anchor = root + np.array([0, -0.15, -0.02])
            membrane_wing(body, rng, chest, centre, root, side, span, arm_r * 0.6, anchor, 2, spread)
        return
    with body.feature("wings"):
        for side in (1, -1):
            direction = unit((1 - spread) * np.array([0.3, 0.6, -1]) + spread * np.array([1, 0.5, -0.4]))
            bends = [0, -30 * (1 - spread), 40 * (1 - spread)]
            points = bent_points(root, direction, span * np.array([0.2, 0.35, 0.45]), Y, bends)
            joints = body.chain(
                chest,
                centre + points * [side, 1, 1],
                arm_r * np.array([0.6, 0.5, 0.4, 0.3]),
                [side_name(side, n) for n in ("wing_1", "wing_2", "wing_3", "wing_end")],
            )
            for joint, end in zip(joints[:-1], joints[1:]):
                a, b = body.positions[joint], body.positions[end]
                chord = span * rng.uniform(0.15, 0.3)
                bone = unit(b - a)
                fall = unit(-Y - (-Y @ bone) * bone)
                body.part(
                    plate(a + fall * chord * 0.4, b + fall * chord * 0.4, chord * 0.5, np.cross(bone, fall)),
                    joint,
                )


def _mitten(body: Body, rng, wrist: int, arm_r: float, name: str) -> None:
    """A mitten hand: one lump to an end joint."""
    side = 1 if body.names[wrist].startswith("l_") else -1
    direction = unit(body.positions[wrist] - body.positions[body.parents[wrist]])
    palm_up = unit(Y - direction * (Y @ direction))
    end = body.joint(side_name(side, name), body.positions[wrist] + direction * rng.uniform(0.07, 0.1), wrist)
    body.lump(wrist, end, arm_r * 0.9, arm_r * 0.45, palm_up)


def _hands(body: Body, rng, wrists: list[int], arm_r: float) -> None:
    """Mitten hands, or 2 to 5 fingers of 2 or 3 joints each when the joint budget allows;
    fingers are thin in 30 % and range from stubby to long."""
    counts = list(DIGITS)
    fingers = int(counts[int(rng.choice(len(counts), p=list(DIGITS.values())))])
    phalanges = int(rng.integers(2, 4))
    while fingers and 2 * fingers * (phalanges + 1) > body.room():
        fingers, phalanges = (
            (fingers, phalanges - 1) if phalanges > 2 else (fingers - 1 if fingers > 2 else 0, 3)
        )
    thin = rng.random() < 0.3
    finger_r = arm_r * (rng.uniform(0.14, 0.2) if thin else rng.uniform(0.22, 0.32))
    reach = rng.uniform(0.45, 0.9)
    for wrist in wrists:
        if not fingers:
            _mitten(body, rng, wrist, arm_r, "hand_end")
            continue
        side = 1 if body.names[wrist].startswith("l_") else -1
        direction = unit(body.positions[wrist] - body.positions[body.parents[wrist]])
        palm_up = unit(Y - direction * (Y @ direction))
        front = unit(np.cross(direction, palm_up)) * side  # towards the thumb
        length = rng.uniform(0.07, 0.1)
        start = body.positions[wrist]
        palm_end = start + direction * length * 0.5
        body.part(segment_ellipsoid(start, palm_end, arm_r * 0.9, arm_r * 0.45, palm_up), wrist)
        names = FINGERS if fingers == 5 else FINGERS[1 : fingers + 1]
        with body.feature("thin_fingers" if thin else ""):
            for k, name in enumerate(names):
                offset = np.linspace(0.7, -0.7, len(names))[k] * arm_r
                base = palm_end + front * offset
                heading = rotate(direction, palm_up, 8 * offset / arm_r)
                if name == "thumb":
                    base, heading = (
                        start + direction * length * 0.2 + front * arm_r * 0.8,
                        unit(direction + front),
                    )
                seg = length * reach * rng.uniform(0.9, 1.1) / phalanges
                curl = rng.uniform(0, 25)
                points = bent_points(
                    base, heading, np.full(phalanges, seg), -front * side, np.full(phalanges, curl)
                )
                body.chain(
                    wrist,
                    points,
                    np.full(phalanges + 1, finger_r),
                    chain_names(side_name(side, name), phalanges + 1),
                    connect=False,
                )
