"""Marine creatures: fish (a spine chain to a tail fin, with pectoral, dorsal and other fins,
sometimes thin barbels and eyeballs; from deep-bodied to eel-like, swimming straight, swaying or
turning) and cephalopods (octopus and squid: a mantle over a head ringed with curling arms).
"""

from __future__ import annotations

import numpy as np

from .bodies import (
    Body,
    X,
    Y,
    Z,
    chain_names,
    curve_points,
    mirror,
    plate,
    rotate,
    segment_ellipsoid,
    side_name,
    sphere,
    tapered,
    unit,
)
from .features import THIN, eyeballs

TURN, BARBELS, EYEBALLS = 0.15, 0.25, 0.4


def marine(rng: np.random.Generator) -> Body:
    """A fish (60%) or a cephalopod."""
    return fish(rng) if rng.random() < 0.6 else cephalopod(rng)


def fish(rng: np.random.Generator) -> Body:
    """A random fish swimming along +z, its body swaying sideways or turning: 12 to 41 joints."""
    turn = rng.uniform(0.15, 0.35) * rng.choice([-1, 1]) if rng.random() < TURN else 0.0
    sway, waves, phase = rng.uniform(0, 0.12), rng.uniform(0.3, 1.2), rng.uniform(0, 2 * np.pi)
    pose = "turn" if turn else "swim" if sway > 0.03 else "straight"
    body = Body("fish", blend=rng.uniform(0.01, 0.03), pose=pose)
    height, head_at = rng.uniform(0.05, 0.22), rng.uniform(0.15, 0.3)
    width = height * rng.uniform(0.35, 0.8)

    def centre(u):  # the body line, u = 0 at the nose to 1 at the base of the tail
        u = np.asarray(u, float)
        return np.stack(
            [sway * u * np.sin(2 * np.pi * waves * u + phase) + turn * u**2, 0.02 * np.sin(3 * u), 0.5 - u],
            -1,
        )

    def thickness(u):  # blunt head, deepest a third of the way back, thin at the tail
        u = np.asarray(u, float)
        return np.maximum((u + 0.05) ** 0.43 * (1.05 - u) / 0.56, 0.15)

    segments = int(rng.integers(4, 15))
    u = np.concatenate([[0.04, head_at / 2, head_at], np.linspace(head_at, 1.0, segments + 1)[1:]])
    root = body.joint("root", centre(u[2]))
    head_points = centre(u[2::-1])
    _, nose = body.trunk(
        root, head_points, ["head", "head_end"], width * thickness(u[2::-1]), height * thickness(u[2::-1])
    )
    names = [f"spine_{i}" for i in range(1, segments)] + ["tail_fin"]
    spine = body.trunk(root, centre(u[2:]), names, width * thickness(u[2:]), height * thickness(u[2:]))
    tail = body.positions[spine[-1]]
    fin_length = rng.uniform(0.12, 0.25)
    back = unit(tail - body.positions[spine[-2]])
    end = body.joint("tail_fin_end", tail + back * fin_length * 0.5, spine[-1])
    body.bone(spine[-1], end, width * 0.2, width * 0.15)
    spread = height * rng.uniform(0.5, 1.5)
    body.part(plate(tail, tail + back * fin_length * 0.6, spread * 0.5, X), spine[-1])
    if rng.random() < 0.6:  # a forked tail
        for up in (1, -1):
            lobe = unit(back + up * Y * rng.uniform(0.6, 1.2))
            body.part(plate(tail, tail + lobe * fin_length, spread * 0.25, X), spine[-1])
    _fins(body, rng, [root, *spine], centre, thickness, width, height)
    if rng.random() < 0.5:
        jaw = body.joint("jaw", body.positions[root] - Y * height * 0.4, root)
        tip = body.joint("jaw_end", body.positions[nose] - Y * height * 0.15 - Z * 0.02, jaw)
        body.lump(jaw, tip, width * 0.6, height * 0.3)
    if rng.random() < BARBELS:
        _barbels(body, rng, body.names.index("head"), centre(0.06), width, height)
    if rng.random() < EYEBALLS:
        at = centre(head_at * 0.45)
        radius = height * thickness(head_at * 0.45) * rng.uniform(0.15, 0.25)
        eyeballs(body, body.names.index("head"), at, [1.0, 0.35, 0.15], radius)
    return body


def _barbels(body: Body, rng, head: int, snout, width: float, height: float) -> None:
    """A pair of thin whisker-like barbels of 2-3 joints and an end hanging from the snout."""
    count = int(rng.integers(2, 4))
    length = height * rng.uniform(0.8, 2.0)
    with body.feature("barbels"):
        for side in (1, -1):
            base = snout + mirror([width * 0.3, -height * 0.2, 0], side)
            heading = mirror(unit([0.6, -0.8, rng.uniform(-0.6, 0.2)]), side)
            points = curve_points(rng, base, heading, length, count, rng.uniform(-60, 60), 10)
            names = chain_names(side_name(side, "barbel"), count + 1)
            body.chain(head, points, np.full(count + 1, THIN), names, connect=False)


def _fins(body: Body, rng, spine: list[int], centre, thickness, width: float, height: float) -> None:
    """Pectoral fins always; a dorsal, pelvic and anal fin sometimes, each a short chain (a fin
    ray) carrying a thin plate, the child of the `spine` joint nearest to its base."""

    def fin(base, direction, length: float, chord: float, normal, names: list[str]) -> None:
        parent = min(spine, key=lambda j: np.linalg.norm(body.positions[j] - base))
        points = base + np.outer(np.linspace(0, 1, len(names)), direction) * length
        joints = body.chain(parent, points, np.full(len(names), width * 0.12), names)
        body.part(plate(points[0], points[-1], chord, normal), joints[0])

    count = int(rng.integers(2, 4))  # joints of each pectoral fin, the same on both sides
    for side in (1, -1):
        at = 0.3
        base = centre(at) + mirror([width * thickness(at) * 0.7, -height * thickness(at) * 0.3, 0], side)
        direction = mirror(unit([1, rng.uniform(-0.8, 0.2), -rng.uniform(0.5, 2)]), side)
        fin(
            base,
            direction,
            height * rng.uniform(0.6, 1.2),
            height * 0.3,
            np.cross(direction, Z),
            chain_names(side_name(side, "pectoral_fin"), count),
        )
    if rng.random() < 0.8:
        at = rng.uniform(0.35, 0.55)
        base = centre(at) + Y * height * thickness(at) * 0.8
        direction = unit([0, 1, -rng.uniform(0.3, 1.5)])
        fin(
            base,
            direction,
            height * rng.uniform(0.5, 1.2),
            height * rng.uniform(0.3, 0.8),
            X,
            chain_names("dorsal_fin", int(rng.integers(2, 4))),
        )
    if rng.random() < 0.5:
        at = rng.uniform(0.45, 0.6)
        for side in (1, -1):
            base = centre(at) + mirror([width * thickness(at) * 0.4, -height * thickness(at) * 0.8, 0], side)
            direction = mirror(unit([0.5, -1, -1]), side)
            fin(
                base,
                direction,
                height * 0.5,
                height * 0.15,
                np.cross(direction, Z),
                chain_names(side_name(side, "pelvic_fin"), 2),
            )
    if rng.random() < 0.4:
        at = rng.uniform(0.7, 0.8)
        base = centre(at) - Y * height * thickness(at) * 0.8
        fin(base, unit([0, -1, -1]), height * 0.5, height * 0.25, X, chain_names("anal_fin", 2))


def cephalopod(rng: np.random.Generator) -> Body:
    """An octopus (8 curling arms sprawled around it) or a squid (a long finned mantle, 8 short
    arms and 2 long tentacles hanging below): 35 to 59 joints."""
    squid = rng.random() < 0.4
    body = Body("squid" if squid else "octopus", blend=rng.uniform(0.015, 0.04))
    head_r = rng.uniform(0.06, 0.12)
    head = body.joint("head", [0, 0, 0])
    body.part(segment_ellipsoid([0, -head_r * 0.3, 0], [0, head_r * 0.3, 0], head_r, head_r * 0.9, Z), head)
    for side in (1, -1):  # eyes
        body.part(sphere(mirror([head_r * 0.75, head_r * 0.2, head_r * 0.25], side), head_r * 0.3), head)
    tilt = rotate(Y, X, -rng.uniform(0, 50))  # the mantle leans back
    size = head_r * (rng.uniform(3, 6) if squid else rng.uniform(1.5, 2.5))
    girth = head_r * rng.uniform(1.0, 1.4) if squid else size * rng.uniform(0.5, 0.7)
    count = 3 if squid else 2
    points = head_r * 0.5 * tilt + np.outer(np.linspace(0, 1, count), tilt) * size
    mantle = body.chain(head, points, np.full(count, head_r * 0.5), chain_names("mantle", count))
    body.part(segment_ellipsoid(points[0], points[-1], girth, girth * rng.uniform(0.8, 1.0), Z), mantle[0])
    if squid:
        for side in (1, -1):
            edge = points[-1] + mirror([girth * 0.5, 0, 0], side) - tilt * size * 0.15
            body.part(
                plate(
                    points[-1] - tilt * size * 0.35,
                    edge + mirror([girth * 0.6, 0, 0], side),
                    girth * 0.35,
                    np.cross(tilt, X),
                ),
                mantle[1],
            )
    arms = 8
    per_arm = int(rng.integers(2, 5)) if squid else int(rng.integers(3, 7))
    span = head_r * (rng.uniform(2, 4) if squid else rng.uniform(3, 6))
    droop = rng.uniform(2, 6) if squid else rng.uniform(0.1, 1.5)
    for k in range(arms + (2 if squid else 0)):
        angle = 2 * np.pi * (k % arms) / arms + rng.normal(0, 0.15) + (np.pi / arms if k >= arms else 0)
        ring = np.array([np.cos(angle), 0, np.sin(angle)])
        base = ring * head_r * 0.6 - Y * head_r * 0.6
        tentacle = k >= arms
        joints = per_arm + 2 if tentacle else per_arm
        length = span * (rng.uniform(1.8, 2.5) if tentacle else rng.uniform(0.8, 1.2))
        heading = unit(ring - Y * droop)
        points = curve_points(
            rng, base, heading, length, joints, rng.uniform(-160, 160) / (3 if squid else 1), 8
        )
        name = f"tentacle_{k - arms + 1}" if tentacle else f"arm_{k + 1}"
        body.chain(
            head, points, tapered(head_r * 0.3, head_r * 0.07, joints + 1), chain_names(name, joints + 1)
        )
    return body
