"""Insectoids (insects with 6 legs, antennae and often wings, sometimes a horn; spiders, some
with long thin legs, and scorpions with 8), standing, crouching or raising their front legs; and
serpents (a long spine chain winding on the ground, rearing up or coiled; sometimes a hood,
horns, a thin forked tongue or eyeballs).
"""

from __future__ import annotations

import numpy as np

from rig_lightning.rig import MAX_JOINTS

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
from .features import THIN, eyeballs, horns

LEG_PARTS = ("coxa", "femur", "tibia", "tarsus")
# insectoid poses: probability, and the scale of the knee bend (crouching folds the legs)
CRAWLER_POSES = {"stand": (0.6, 1.0), "crouch": (0.25, 1.4), "raised_front": (0.15, 1.0)}
BEETLE_HORN, THIN_LEGS = 0.25, 0.4
SERPENT_POSES = {"slither": 0.5, "rearing": 0.3, "coiled": 0.2}
HOOD, SNAKE_HORNS, TONGUE, SNAKE_EYEBALLS = 0.3, 0.1, 0.3, 0.3


def insectoid(rng: np.random.Generator) -> Body:
    """An insect (6 legs), a spider or a scorpion (8 legs): 35 to 63 joints."""
    variant = str(rng.choice(["insect", "spider", "scorpion"], p=[0.5, 0.3, 0.2]))
    names = list(CRAWLER_POSES)
    pose = names[int(rng.choice(len(names), p=[CRAWLER_POSES[n][0] for n in names]))]
    body = Body(variant, blend=rng.uniform(0.005, 0.015), pose=pose)
    size = rng.uniform(0.08, 0.16)  # thorax length
    girth = size * rng.uniform(0.3, 0.5)
    thorax = body.joint("thorax", [0, size * rng.uniform(1.5, 3) / CRAWLER_POSES[pose][1], 0])
    centre = body.positions[thorax]
    body.part(segment_ellipsoid(centre - Z * size / 2, centre + Z * size / 2, girth, girth * 0.8), thorax)
    head_r = girth * rng.uniform(0.7, 1.1)
    points = centre + np.outer([size * 0.5, size * 0.5 + head_r * 1.6], Z + Y * rng.uniform(-0.3, 0.3))
    head, _ = body.chain(thorax, points, [girth * 0.4, girth * 0.3], ["head", "head_end"])
    body.part(segment_ellipsoid(points[0], points[1], head_r, head_r * 0.9), head)
    _abdomen(body, rng, thorax, size, girth, variant)
    pairs = 3 if variant == "insect" else 4
    per_leg = 5 if rng.random() < 0.6 else 4
    thin = variant == "spider" and rng.random() < THIN_LEGS
    with body.feature("thin_legs" if thin else ""):
        for k in range(pairs):
            for side in (1, -1):
                raise_leg = pose == "raised_front" and k == 0
                _leg(
                    body,
                    rng,
                    thorax,
                    side,
                    k,
                    pairs,
                    per_leg,
                    size,
                    girth,
                    CRAWLER_POSES[pose][1],
                    thin,
                    raise_leg,
                )
    if variant == "insect":
        _antennae(body, rng, head, head_r)
        if rng.random() < 0.6:
            _wings(body, rng, thorax, size, girth)
        if rng.random() < BEETLE_HORN:
            with body.feature("horns"):
                base = body.positions[head] + Y * head_r * 0.5
                tip = base + unit([0, 1, rng.uniform(0.3, 1.5)]) * head_r * rng.uniform(1, 2.5)
                body.chain(
                    head,
                    np.array([base, tip]),
                    [head_r * 0.3, head_r * 0.1],
                    ["horn", "horn_end"],
                    connect=False,
                )
    if variant == "scorpion":
        for side in (1, -1):
            _pincer(body, rng, head, side, size, girth)
    elif rng.random() < 0.5:
        for side in (1, -1):  # mandibles or chelicerae
            base = body.positions[head] + mirror([head_r * 0.4, -head_r * 0.3, head_r * 0.9], side)
            tip = base + mirror(unit([-0.3, -0.3, 1]), side) * head_r * rng.uniform(0.6, 1.2)
            body.chain(
                head,
                np.array([base, tip]),
                [head_r * 0.2, head_r * 0.1],
                [side_name(side, "mandible"), side_name(side, "mandible_end")],
            )
    return body


def _abdomen(body: Body, rng, thorax: int, size: float, girth: float, variant: str) -> None:
    """Abdomen segments behind the thorax: long in insects, a round bulb in spiders, a
    segmented body and a tail curling over the back ending in a sting in scorpions."""
    count = 1 if variant == "spider" else int(rng.integers(1, 4))
    length = size * (rng.uniform(1.0, 2.0) if variant == "spider" else rng.uniform(0.8, 2.5))
    start = body.positions[thorax] - Z * size * 0.45
    points = start + np.outer(np.linspace(0, 1, count + 1), rotate(-Z, X, rng.uniform(-25, 10))) * length
    bulge = girth * (rng.uniform(1.3, 2.2) if variant == "spider" else rng.uniform(0.9, 1.3))
    names = (
        chain_names("abdomen", count + 1)
        if variant != "scorpion"
        else [f"abdomen_{i}" for i in range(1, count + 2)]
    )
    profile = np.full(count + 2, bulge * 0.6)
    profile[0] = girth * 0.5
    joints = body.trunk(thorax, np.vstack([body.positions[thorax], points]), names, profile, profile * 0.85)
    body.part(segment_ellipsoid(points[0], points[-1], bulge, bulge * 0.85), joints[0])  # the belly
    if variant != "scorpion":
        return
    segments = int(rng.integers(4, 7))
    rise = rotate(-Z, X, rng.uniform(20, 50))
    tail = curve_points(
        rng,
        body.positions[joints[-1]],
        rise,
        size * rng.uniform(1.5, 2.5),
        segments,
        rng.uniform(120, 220),
        5,
        axis=X,
    )
    body.chain(
        joints[-1], tail[1:], tapered(girth * 0.35, girth * 0.2, segments), chain_names("tail", segments)
    )


def _leg(
    body: Body,
    rng,
    thorax: int,
    side: int,
    pair: int,
    pairs: int,
    per_leg: int,
    size: float,
    girth: float,
    bend: float,
    thin: bool,
    raised: bool,
) -> None:
    """One jointed leg: coxa (optional), femur rising out, tibia and tarsus down to the ground;
    front legs reach forward, hind legs back. `bend` scales the knee, `thin` makes it long and
    thin, `raised` lifts it off the ground, reaching forward."""
    along = (0.5 - (pair + 0.5) / pairs) * size * 0.9
    yaw = (0.5 - pair / (pairs - 1)) * rng.uniform(60, 120) + rng.normal(0, 10)
    out = rotate(X, Y, -yaw)  # left side: forward legs turn towards +z
    reach = size * rng.uniform(0.8, 2.2) * (1.2 if pair in (0, pairs - 1) else 1) * (1.6 if thin else 1)
    segments = per_leg - 1  # coxa (when there is one), femur, tibia, tarsus
    lengths = (reach * np.array([0.12, 0.4, 0.45, 0.3]))[-segments:]
    bends = np.array([0, -rng.uniform(15, 60), rng.uniform(60, 120) * bend, rng.uniform(10, 40)])[-segments:]
    if raised:
        bends = np.array([0, -rng.uniform(40, 70), rng.uniform(20, 50), rng.uniform(0, 20)])[-segments:]
    axis = np.cross(Y, out)  # turning about it lowers the leg (positive) or lifts it
    points = bent_points([girth * 0.7, -girth * 0.2, along], out, lengths, axis, bends)
    points = body.positions[thorax] + points * [side, 1, 1]
    names = [side_name(side, f"leg_{pair + 1}_{n}") for n in LEG_PARTS[-segments:]] + [
        side_name(side, f"leg_{pair + 1}_end")
    ]
    radius = girth * (rng.uniform(0.05, 0.09) if thin else rng.uniform(0.12, 0.2))
    body.chain(thorax, points, tapered(radius, radius * 0.5, per_leg), names)


def _antennae(body: Body, rng, head: int, head_r: float) -> None:
    count = int(rng.integers(2, 4))
    length = head_r * rng.uniform(2, 9)
    for side in (1, -1):
        base = body.positions[head] + mirror([head_r * 0.4, head_r * 0.6, head_r * 0.6], side)
        heading = mirror(unit([rng.uniform(0.2, 1), rng.uniform(0.3, 1), 1]), side)
        points = curve_points(rng, base, heading, length, count, rng.uniform(-60, 60), 10)
        with body.feature("antennae"):
            body.chain(
                head,
                points,
                tapered(head_r * 0.12, head_r * 0.08, count + 1),
                chain_names(side_name(side, "antenna"), count + 1),
            )


def _wings(body: Body, rng, thorax: int, size: float, girth: float) -> None:
    """One or two pairs of flat wings from the top of the thorax, folded back or spread."""
    pairs = 2 if rng.random() < 0.5 else 1
    length = size * rng.uniform(1.5, 3)
    for k in range(pairs):
        spread = rng.uniform(10, 90)
        for side in (1, -1):
            base = body.positions[thorax] + mirror([girth * 0.3, girth * 0.6, size * (0.2 - 0.3 * k)], side)
            heading = mirror(unit(rotate(-Z, Y, -spread) + Y * rng.uniform(0, 0.4)), side)
            tip = base + heading * length
            names = [side_name(side, f"wing_{k + 1}"), side_name(side, f"wing_{k + 1}_end")]
            wing, _ = body.chain(
                thorax, np.array([base, base + heading * length * 0.8]), [girth * 0.1, girth * 0.08], names
            )
            body.part(
                plate(
                    base + heading * length * 0.1,
                    tip,
                    length * rng.uniform(0.15, 0.3),
                    Y - (Y @ heading) * heading,
                ),
                wing,
            )


def _pincer(body: Body, rng, head: int, side: int, size: float, girth: float) -> None:
    """A scorpion's pedipalp: three segments forward and a claw with two fingers."""
    lengths = size * np.array([0.5, 0.5, 0.4]) * rng.uniform(0.8, 1.4)
    bends = [0, rng.uniform(60, 110), -rng.uniform(30, 60)]  # the elbow turns the claw forward
    points = bent_points([girth * 0.5, -girth * 0.2, 0], unit([1, 0.1, 0.6]), lengths, -Y, bends)
    points = body.positions[head] + points * [side, 1, 1]
    names = [side_name(side, n) for n in ("palp_1", "palp_2", "claw")]
    claw = body.chain(head, points, girth * np.array([0.25, 0.3, 0.4]), names)[-1]
    tip = unit(points[-1] - points[-2])
    for finger in ("upper", "lower"):
        gape = rotate(tip, np.cross(tip, Y), rng.uniform(5, 25) * (1 if finger == "upper" else -1))
        body.chain(
            claw,
            np.array([points[-1] + gape * size * 0.35]),
            [girth * 0.15],
            [side_name(side, f"claw_{finger}_end")],
        )


def serpent(rng: np.random.Generator) -> Body:
    """A snake winding along the ground, rearing up or coiled: 11 to 64 joints."""
    names = list(SERPENT_POSES)
    pose = names[int(rng.choice(len(names), p=list(SERPENT_POSES.values())))]
    body = Body("snake", blend=rng.uniform(0.005, 0.02), pose=pose)
    hood, snake_horns, tongue = (
        rng.random() < p for p in (HOOD if pose != "slither" else 0.0, SNAKE_HORNS, TONGUE)
    )
    extras = (
        5 + 8 * snake_horns + 4 * tongue
    )  # root, head, its end, jaw and its end; the most horns take; tongue
    segments = min(int(rng.integers(8, 56)), MAX_JOINTS - extras)
    radius = rng.uniform(0.02, 0.03 if pose == "coiled" else 0.045)  # coiled: thin enough to wind a full turn
    s = np.linspace(0, 1, segments + 1)
    if pose == "coiled":
        points = _coil(s, radius * rng.uniform(2.3, 2.8), radius * rng.uniform(1.5, 2.5))
        rear = rng.uniform(0.05, 0.2)
    else:
        # the heading angle follows a sum of two waves; the front may rise off the ground
        turns = rng.uniform(0.3, 1.3) * np.sin(2 * np.pi * rng.uniform(0.5, 2.5) * s + rng.uniform(0, 6.3))
        turns += rng.uniform(-0.4, 0.4) * np.sin(2 * np.pi * rng.uniform(2, 5) * s + rng.uniform(0, 6.3))
        rear = rng.uniform(0.1, 0.35) if pose == "rearing" else 0.0
        steps = np.stack([np.sin(turns), np.zeros_like(s), -np.cos(turns)], 1) / segments
        points = np.cumsum(np.vstack([np.zeros(3), steps[:-1]]), 0)
    lift = np.clip(1 - s / 0.25, 0, 1) ** 2 * rear
    points[:, 1] += lift + radius
    profile = radius * np.clip(np.minimum(0.6 + 4 * s, (1.05 - s) * 3), 0.15, 1)
    root = body.joint("neck", points[0])
    names = [f"spine_{i}" for i in range(1, segments)] + ["tail_end"]
    flat = rng.uniform(0.75, 1.0)
    spine = body.trunk(root, points, names, profile, profile * flat)
    forward = unit(points[0] - points[1] + Y * rear * rng.uniform(0, 3))
    head_r = radius * rng.uniform(1.0, 1.5)
    length = head_r * rng.uniform(2.5, 4)
    head, tip = body.chain(
        root,
        points[0] + np.outer([0.25, 1], forward) * length,
        [radius * 0.6, radius * 0.3],
        ["head", "head_end"],
    )
    body.lump(head, tip, head_r, head_r * 0.7, start=body.positions[head] - forward * length * 0.2)
    if rng.random() < 0.5:
        jaw = body.joint("jaw", body.positions[head] - Y * head_r * 0.3, head)
        drop = unit(forward - Y * rng.uniform(0, 0.6))
        end = body.joint("jaw_end", body.positions[jaw] + drop * length * 0.65, jaw)
        body.lump(jaw, end, head_r * 0.8, head_r * 0.35)
    across = unit(np.cross(Y, forward))
    if hood:
        with body.feature("hood"):
            for joint in spine[: min(3, segments - 1)]:
                at = body.positions[joint]
                reach = across * radius * rng.uniform(2, 3.5)
                body.part(plate(at - reach, at + reach, radius * 0.8, forward), joint)
    if snake_horns:
        horns(
            body,
            rng,
            head,
            body.positions[head],
            [head_r * 0.5, head_r * 0.5, 0],
            unit([0.4, 1, -0.5]),
            head_r * rng.uniform(0.8, 2),
            head_r * 0.3,
        )
    if tongue:
        _tongue(body, rng, head, body.positions[tip], forward, head_r)
    if rng.random() < SNAKE_EYEBALLS:
        eyeballs(
            body,
            head,
            body.positions[head] + forward * length * 0.2,
            [0.8, 0.5, 0.2],
            head_r * rng.uniform(0.2, 0.3),
        )
    return body


def _coil(s: np.ndarray, spacing: float, inner: float) -> np.ndarray:
    """Points at arc lengths `s` (0 at the head, in the middle, to 1 at the tail) along a flat
    spiral whose turns lie `spacing` apart, starting `inner` from its centre."""
    theta = np.linspace(0, 200 * np.pi, 20001)
    r = inner + spacing * theta / (2 * np.pi)
    arc = np.concatenate([[0], np.cumsum(np.hypot(np.diff(r), r[1:] * np.diff(theta)))])
    angle = np.interp(s, arc, theta)
    r = inner + spacing * angle / (2 * np.pi)
    return np.stack([r * np.cos(angle), np.zeros_like(s), r * np.sin(angle)], 1)


def _tongue(body: Body, rng, head: int, mouth, forward, head_r: float) -> None:
    """A thin forked tongue flicking out of the mouth: a stem joint and two tips."""
    with body.feature("tongue"):
        stem = mouth + forward * head_r * rng.uniform(0.8, 1.5) - Y * head_r * 0.2
        points = np.array([mouth - forward * head_r * 0.3, stem])
        tongue = body.chain(head, points, [THIN, THIN], ["tongue", "tongue_fork"])[-1]
        across = unit(np.cross(Y, forward))
        for side in (1, -1):
            tip = stem + (forward + across * side * rng.uniform(0.3, 0.7)) * head_r * rng.uniform(0.4, 0.8)
            body.chain(tongue, np.array([tip]), [THIN], [side_name(side, "tongue_end")])
