"""Articulated rigid objects: desk lamps, cabinets with doors and drawers, robot arms and
wheeled vehicles. Every part is moved by one joint (skinned one-hot to it), as in rigged
product models; the parts are posed at random (doors ajar, drawers pulled, arms bent).
"""

from __future__ import annotations

import numpy as np

from .bodies import Body, X, Y, Z, box, cylinder, rotate, unit
from .sdf import RoundCone


def articulated(rng: np.random.Generator) -> Body:
    """One of the object kinds, drawn uniformly."""
    return [desk_lamp, cabinet, robot_arm, vehicle][int(rng.integers(4))](rng)


def desk_lamp(rng: np.random.Generator) -> Body:
    """A weighted base, a swivel, two or three arm links (single or twin rods) and a shade:
    6 or 7 joints."""
    body = Body("desk_lamp", rigid=True)
    base_r, base_h, rod_r = rng.uniform(0.08, 0.15), rng.uniform(0.015, 0.04), rng.uniform(0.006, 0.012)
    base = body.joint("base", [0, base_h / 2, 0])
    body.part(cylinder([0, base_h / 2, 0], Y, base_r, base_h / 2), base)
    swivel = body.joint("swivel", [0, base_h + 0.015, 0], base)
    body.part(cylinder(body.positions[swivel], Y, rod_r * 3, 0.02), swivel)
    parent, at = swivel, body.positions[swivel] + Y * 0.02
    heading = rotate(Y, X, rng.uniform(-50, 50))
    twin = rng.random() < 0.5
    links = int(rng.integers(2, 4))
    for k, name in enumerate(["shoulder", "elbow", "elbow_2"][:links]):
        joint = body.joint(name, at, parent)
        length = rng.uniform(0.2, 0.4)
        end = at + heading * length
        offsets = (-2 * rod_r, 2 * rod_r) if twin else (0.0,)
        for dx in offsets:
            body.part(RoundCone(at + X * dx, end + X * dx, rod_r, rod_r), joint)
        body.part(cylinder(at, X, rod_r * 1.6, rod_r * (3.5 if twin else 1.8)), joint)  # the hinge
        heading = rotate(heading, X, rng.uniform(-150, 150) if k == 0 else rng.uniform(-120, 120))
        parent, at = joint, end
    head = body.joint("head", at, parent)
    body.part(cylinder(at, X, rod_r * 1.6, rod_r * (3.5 if twin else 1.8)), head)
    shade = rotate(heading, X, rng.uniform(-90, 90))
    size = rng.uniform(0.06, 0.14)
    body.part(RoundCone(at, at + shade * size, size * 0.2, size * rng.uniform(0.4, 0.7)), head)
    body.joint("head_end", at + shade * size * 0.7, head)
    return body


def cabinet(rng: np.random.Generator) -> Body:
    """A carcass on optional legs, its front split into columns of doors (hinged on one side,
    ajar or shut) or drawers (in or pulled out): 5 to 13 joints."""
    body = Body("cabinet", rigid=True)
    width, height, depth = rng.uniform(0.4, 1.0), rng.uniform(0.4, 1.2), rng.uniform(0.25, 0.5)
    legs = rng.uniform(0.03, 0.12) if rng.random() < 0.5 else 0.0
    centre = np.array([0, legs + height / 2, 0])
    carcass = body.joint("body", centre)
    body.part(box(centre, [width / 2, height / 2, depth / 2]), carcass)
    if legs:
        for sx in (-1, 1):
            for sz in (-1, 1):
                body.part(
                    cylinder(
                        [sx * width * 0.42, legs / 2 + 0.01, sz * depth * 0.4], Y, 0.02, legs / 2 + 0.01
                    ),
                    carcass,
                )
    columns = _cabinet_layout(rng)
    thickness = rng.uniform(0.015, 0.03)
    front = depth / 2 + thickness * 0.3  # panels sink a little into the carcass so they join it
    counts = {"door": 0, "drawer": 0}
    for c, (kind, cells) in enumerate(columns):
        cell_w, cell_h = width / len(columns), height / cells
        for r in range(cells):
            counts[kind] += 1
            name = f"{kind}_{counts[kind]}"
            x = -width / 2 + (c + 0.5) * cell_w
            y = legs + (r + 0.5) * cell_h
            panel = np.array([cell_w / 2 - 0.006, cell_h / 2 - 0.006, thickness / 2])
            if kind == "door":
                _door(body, rng, carcass, name, np.array([x, y, front]), panel)
            else:
                _drawer(body, rng, carcass, name, np.array([x, y, front]), panel, depth)
    return body


def _cabinet_layout(rng) -> list[tuple[str, int]]:
    """Columns of (kind, cells), with 4 to 12 panels in all."""
    while True:
        columns = [
            ("door", int(rng.integers(1, 3))) if rng.random() < 0.5 else ("drawer", int(rng.integers(2, 5)))
            for _ in range(int(rng.integers(1, 4)))
        ]
        if sum(cells for _, cells in columns) >= 4:
            return columns


def _door(body: Body, rng, carcass: int, name: str, centre: np.ndarray, half: np.ndarray) -> None:
    """A door panel hinged at its left or right edge, turned open about its hinge joint."""
    hinge_side = 1 if rng.random() < 0.5 else -1
    hinge = centre + X * hinge_side * half[0]
    angle = rng.uniform(0, 110) if rng.random() < 0.7 else 0.0
    joint = body.joint(name, hinge, carcass)
    body.part(cylinder(hinge, Y, half[2] * 1.5, half[1] * 0.9), joint)  # the hinge barrel

    def swing(point):  # the door turns outwards about its hinge
        return hinge + rotate(point - hinge, Y, hinge_side * angle)

    forward = rotate(Z, Y, hinge_side * angle)
    body.part(box(swing(centre), half, forward), joint)
    handle = centre - X * hinge_side * half[0] * 0.8 + Z * half[2]
    body.part(box(swing(handle), [0.008, min(half[1] * 0.3, 0.05), 0.012], forward), joint)


def _drawer(
    body: Body, rng, carcass: int, name: str, centre: np.ndarray, half: np.ndarray, depth: float
) -> None:
    """A drawer front with its box behind it, pulled out part way."""
    pull = rng.uniform(0, 0.7) * depth if rng.random() < 0.6 else 0.0
    front = centre + Z * pull
    joint = body.joint(name, front, carcass)
    body.part(box(front, half), joint)
    body.part(box(front - Z * depth * 0.45, [half[0] * 0.9, half[1] * 0.8, depth * 0.45]), joint)
    body.part(box(front + Z * half[2], [min(half[0] * 0.3, 0.06), 0.008, 0.012]), joint)


def robot_arm(rng: np.random.Generator) -> Body:
    """A turntable on a base, 3 to 6 revolute links with motor housings, and a two-finger
    gripper or a tool: 7 to 10 joints."""
    body = Body("robot_arm", rigid=True)
    base_r, base_h = rng.uniform(0.08, 0.14), rng.uniform(0.04, 0.1)
    radius = rng.uniform(0.025, 0.05)
    base = body.joint("base", [0, base_h / 2, 0])
    body.part(cylinder([0, base_h / 2, 0], Y, base_r, base_h / 2), base)
    turntable = body.joint("turntable", [0, base_h + 0.02, 0], base)
    body.part(cylinder(body.positions[turntable], Y, radius * 1.8, 0.025), turntable)
    names = ["shoulder", "elbow"] + [f"wrist_{i}" for i in range(1, int(rng.integers(2, 5)))]
    axis = rotate(X, Y, rng.uniform(0, 360))  # the first hinge axis: horizontal, any azimuth
    heading, at, parent = Y, body.positions[turntable] + Y * radius, turntable
    for k, name in enumerate(names):
        joint = body.joint(name, at, parent)
        heading = rotate(heading, axis, rng.uniform(-100, 100))
        r = radius * 0.85**k
        end = at + heading * rng.uniform(0.15, 0.35) * 0.8**k
        body.part(cylinder(at, axis, r * 1.3, r * 1.2), joint)  # the motor housing
        body.part(RoundCone(at, end, r, r * 0.9), joint)
        if rng.random() < 0.4:  # a wrist roll: later hinges turn about another axis
            axis = unit(rotate(axis, heading, rng.uniform(-90, 90)))
        parent, at = joint, end
    flange = body.joint("flange", at, parent)
    r = radius * 0.85 ** len(names)
    body.part(cylinder(at, heading, r * 1.2, r * 0.5), flange)
    side = unit(np.cross(heading, axis))
    if rng.random() < 0.7:
        palm = at + heading * r
        body.part(box(palm, [r * 0.6, r * 2.2, r * 0.5], heading, side), flange)
        gap = r * rng.uniform(0.6, 1.8)
        for sign, name in ((1, "finger_l"), (-1, "finger_r")):
            finger = body.joint(name, palm + side * sign * gap + heading * r * 0.5, flange)
            body.part(
                box(body.positions[finger] + heading * r * 1.2, [r * 0.3, r * 0.5, r * 1.6], heading, side),
                finger,
            )
    else:
        body.part(RoundCone(at, at + heading * r * 4, r * 0.6, r * 0.15), flange)
        body.joint("tool_end", at + heading * r * 3.5, flange)
    return body


def vehicle(rng: np.random.Generator) -> Body:
    """A chassis on 2 or 3 axles of wheels, often a cabin with doors, sometimes a turret with
    a barrel: 5 to 12 joints."""
    body = Body("vehicle", rigid=True)
    length, width, height = rng.uniform(0.6, 1.0), rng.uniform(0.3, 0.5), rng.uniform(0.1, 0.2)
    wheel_r, wheel_w = rng.uniform(0.06, 0.14), rng.uniform(0.03, 0.07)
    centre = np.array([0, wheel_r * 0.6 + height / 2, 0])
    chassis = body.joint("body", centre)
    body.part(box(centre, [width / 2, height / 2, length / 2]), chassis)
    axles = int(rng.integers(2, 4))
    for k, z in enumerate(np.linspace(length * 0.35, -length * 0.35, axles)):
        for side, letter in ((1, "l"), (-1, "r")):
            hub = np.array([side * (width / 2 - wheel_w * 0.3), wheel_r, z])
            body.part(
                cylinder(hub, X, wheel_r, wheel_w / 2), body.joint(f"wheel_{k + 1}_{letter}", hub, chassis)
            )
    top = centre[1] + height / 2
    if rng.random() < 0.8:
        cabin = np.array([width / 2 * 0.9, rng.uniform(0.06, 0.14), length * rng.uniform(0.15, 0.35)])
        cabin_at = np.array([0, top + cabin[1] - 0.01, rng.uniform(-0.15, 0.2) * length])
        body.part(box(cabin_at, cabin), chassis)
        if rng.random() < 0.6:
            for side, letter in ((1, "l"), (-1, "r")):
                hinge = cabin_at + np.array([side * (cabin[0] + 0.004), 0, cabin[2] * 0.9])
                angle = -side * rng.uniform(0, 70)  # the rear edge swings out
                joint = body.joint(f"door_{letter}", hinge, chassis)
                half = cabin[2] * 0.85
                middle = hinge + rotate(-Z * (half - 0.01), Y, angle)  # reaching just past the hinge
                body.part(box(middle, [0.008, cabin[1] * 0.9, half], rotate(Z, Y, angle)), joint)
    if rng.random() < 0.3:
        turret = body.joint("turret", [0, top + 0.03, -length * 0.1], chassis)
        ring = width * rng.uniform(0.25, 0.4)
        body.part(cylinder(body.positions[turret], Y, ring, 0.04), turret)
        aim = rotate(rotate(Z, X, -rng.uniform(0, 30)), Y, rng.uniform(-180, 180))
        barrel = body.joint("barrel", body.positions[turret] + unit(aim * [1, 0, 1]) * ring * 0.8, turret)
        reach = length * rng.uniform(0.4, 0.7)
        body.part(
            RoundCone(body.positions[barrel], body.positions[barrel] + aim * reach, 0.015, 0.012), barrel
        )
        body.joint("barrel_end", body.positions[barrel] + aim * reach * 0.95, barrel)
    return body
