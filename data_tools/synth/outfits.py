"""Clothing and accessories: loose layers (see `layers`) that characters wear and hold.

Clothing is a shell around the body, skinned smoothly like the body under it, as garments in
game rigs are: a shirt (sleeves short or long, sometimes down over the hips), trousers or shorts,
a skirt, a robe, or a shirt with trousers or a skirt. Accessories are rigid, each weighted wholly
to the joint that carries it: a hat or a helmet (head), a backpack (chest), a belt (pelvis), a
sword or a staff (right wrist), a shield (left elbow, on the forearm); and for animals a collar
(neck) and a saddle (back).
"""

from __future__ import annotations

import numpy as np

from .bodies import Body, X, Y, Z, box, cylinder, sphere, unit
from .layers import Prop, Shell
from .sdf import RoundCone

# outfit: probability (the same in every pose that allows it; robes and skirts need legs
# straight below the hips, so crouching and sitting characters wear trousers instead)
OUTFITS = {
    "none": 0.45,
    "shirt": 0.15,
    "trousers": 0.10,
    "shirt_trousers": 0.10,
    "robe": 0.08,
    "skirt": 0.06,
    "shirt_skirt": 0.06,
}
HEADWEAR = {"none": 0.8, "hat": 0.12, "helmet": 0.08}
HELD = {"none": 0.85, "sword": 0.1, "staff": 0.05}  # in the right hand
BACKPACK, BELT, SHIELD = 0.12, 0.12, 0.1


def dress(body: Body, rng, standing: bool, head_centre, head_r: float, up, hip_r: float) -> None:
    """Clothe a biped and give it accessories at the rates above; `hip_r` is the half width of
    its hips with the thighs, `head_centre`, `head_r` and `up` place its head."""
    joint = body.names.index
    spine = [joint(n) for n in body.names if n.startswith("spine_")]
    pelvis = joint("pelvis")
    arms = [joint(f"{s}_{n}") for s in "lr" for n in ("clavicle", "shoulder") if f"{s}_{n}" in body.names]
    headwear = str(rng.choice(list(HEADWEAR), p=list(HEADWEAR.values())))
    if headwear != "none":
        _headwear(body, rng, headwear, joint("head"), np.asarray(head_centre), head_r, up)
    if rng.random() < BACKPACK:
        _backpack(body, rng, spine[-1], joint("neck"))
    held = str(rng.choice(list(HELD), p=list(HELD.values())))
    if held != "none":
        _held(body, rng, held, joint("r_wrist"))
    if rng.random() < SHIELD:
        _shield(body, rng, joint("l_elbow"), joint("l_wrist"))
    # clothing comes after the props, so it opens around a backpack or a shield on a sleeve
    outfit = str(rng.choice(list(OUTFITS), p=list(OUTFITS.values())))
    if not standing:
        outfit = {"robe": "shirt_trousers", "skirt": "trousers", "shirt_skirt": "shirt_trousers"}.get(
            outfit, outfit
        )
    waist = body.positions[spine[0]] * 0.4 + body.positions[pelvis] * 0.6
    cut_waist = ((waist, Y),)
    hulls = ()
    if "shirt" in outfit or outfit == "robe":
        sleeves = [joint(f"{s}_elbow") for s in "lr"] if rng.random() < 0.5 else []
        hips = [pelvis] if outfit == "robe" or (outfit == "shirt" and rng.random() < 0.4) else []
        covers = body.parts_of(spine + arms + sleeves + hips)
        cuts = ()
        if outfit == "robe":
            hulls, cuts = _drape(body, rng, pelvis, hip_r, "ankle")
        body.wear(Shell("robe" if outfit == "robe" else "shirt", covers, hulls, cuts))
    if "trousers" in outfit:
        segments = ("hip", "knee") if rng.random() < 0.7 else ("hip",)  # trousers or shorts
        legs = [joint(f"{s}_{n}") for s in "lr" for n in segments]
        body.wear(Shell("trousers", body.parts_of([pelvis, *legs]), (), cut_waist))
    if "skirt" in outfit:
        hulls, cuts = _drape(body, rng, pelvis, hip_r, "knee")
        body.wear(Shell("skirt", body.parts_of([pelvis]), hulls, cut_waist + cuts))
    if rng.random() < BELT:
        band = rng.uniform(0.015, 0.03)
        cuts = ((waist + Y * band, Y), (waist - Y * band, -Y))
        # over a skirt or a robe it goes round the cone they hang over, as they do
        body.wear(
            Shell(
                "belt",
                body.parts_of([pelvis, spine[0]]),
                hulls,
                cuts,
                owner=pelvis,
                over=int(outfit != "none"),
            )
        )


def _drape(body: Body, rng, pelvis: int, hip_r: float, down_to: str) -> tuple[tuple, tuple]:
    """The cone a skirt or a robe hangs over, from the hips down to the knees or ankles, and
    the cut that opens its hem."""
    ends = [body.positions[body.names.index(f"{s}_{down_to}")] for s in "lr"]
    top = np.asarray(body.positions[pelvis])
    bottom = (ends[0] + ends[1]) / 2
    spread = np.linalg.norm(ends[0] - ends[1]) / 2
    hull = RoundCone(top, bottom, hip_r, max(hip_r, spread) * rng.uniform(1.1, 1.6))
    hem = bottom + Y * hip_r * rng.uniform(0.1, 0.5)
    return (hull,), ((hem, -Y),)


def _headwear(body: Body, rng, kind: str, head: int, centre: np.ndarray, radius: float, up) -> None:
    """A hat (a crown and a brim, resting on the head) or a helmet (a dome over the head)."""
    if kind == "helmet":
        brow = centre - up * radius * rng.uniform(-0.1, 0.4)
        body.wear(Shell("helmet", body.parts_of([head]), (), ((brow, -up),), owner=head))
        return
    crown_h = radius * rng.uniform(0.5, 1.3)
    base = centre + up * radius * rng.uniform(0.5, 0.7)
    crown = cylinder(base + up * crown_h / 2, up, radius * rng.uniform(0.85, 1.05), crown_h / 2)
    brim = cylinder(base, up, radius * rng.uniform(1.4, 2.0), radius * 0.03)
    body.wear(Prop("hat", head, (crown, brim)))


def _backpack(body: Body, rng, chest: int, neck: int) -> None:
    """A box resting on the back, carried by the top spine joint."""
    a, b = np.asarray(body.positions[chest]), np.asarray(body.positions[neck])
    along = unit(b - a)
    back = unit(-Z + along * along[2])  # -z square to the spine
    size = np.array([rng.uniform(0.06, 0.11), rng.uniform(0.08, 0.14), rng.uniform(0.03, 0.06)])
    centre = body.surface([body.parents[chest], chest], (a + b) / 2, back) + back * size[2] * 0.6
    body.wear(Prop("backpack", chest, (box(centre, size, forward=back, up=along),)))


def _hand_frame(body: Body, wrist: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The wrist's position, the forearm's direction and the direction to the thumb."""
    at = np.asarray(body.positions[wrist])
    direction = unit(at - body.positions[body.parents[wrist]])
    palm_up = unit(Y - direction * (Y @ direction))
    side = 1 if body.names[wrist].startswith("l_") else -1
    return at, direction, unit(np.cross(direction, palm_up)) * side


def _held(body: Body, rng, kind: str, wrist: int) -> None:
    """A sword (blade to the front of the fist) or a staff (upright) through the right hand."""
    at, direction, thumb = _hand_frame(body, wrist)
    grip = at + direction * 0.035
    if kind == "staff":
        length = rng.uniform(0.5, 1.0)
        axis = unit(Y + thumb * rng.uniform(0, 0.5))
        parts = (
            RoundCone(grip - axis * length * 0.6, grip + axis * length * 0.4, 0.012, 0.012),
            sphere(grip + axis * length * 0.42, rng.uniform(0.02, 0.04)),
        )
    else:
        blade = rng.uniform(0.25, 0.55)
        axis = unit(thumb + Y * rng.uniform(-0.3, 0.6))
        across = unit(np.cross(axis, direction))
        guard = grip + axis * 0.05
        parts = (
            RoundCone(grip - axis * 0.05, guard, 0.01, 0.01),
            box(guard, [rng.uniform(0.03, 0.06), 0.008, 0.008], forward=axis, up=across),
            box(
                guard + axis * blade / 2,
                [rng.uniform(0.012, 0.025), 0.004, blade / 2],
                forward=axis,
                up=across,
            ),
        )
    body.wear(Prop(kind, wrist, parts))


def _shield(body: Body, rng, elbow: int, wrist: int) -> None:
    """A round or square shield strapped to the outside of the left forearm."""
    a, b = np.asarray(body.positions[elbow]), np.asarray(body.positions[wrist])
    along = unit(b - a)
    outward = X - along * along[0]  # away from the body (the left side is +x) ...
    if np.linalg.norm(outward) < 0.5:  # ... or to the front when the arm points sideways
        outward = Z - along * along[2]
    outward = unit(outward)
    size = rng.uniform(0.07, 0.13)
    centre = (a + b) / 2 + outward * rng.uniform(0.05, 0.08)
    round_shield = rng.random() < 0.6
    shape = (
        cylinder(centre, outward, size, 0.006)
        if round_shield
        else box(centre, [size, 0.006, size * 1.2], along, outward)
    )
    body.wear(Prop("shield", elbow, (shape,)))


def collar_and_saddle(body: Body, rng, neck: int, spine: list[int], collar: float, saddle: float) -> None:
    """An animal's collar (a band around the base of the neck) with probability `collar`, and a
    saddle (over the middle of the back) with probability `saddle`; both rigid shells."""
    if rng.random() < collar:
        a, b = np.asarray(body.positions[neck]), np.asarray(body.positions[body.names.index("head")])
        along = unit(b - a)
        band = rng.uniform(0.01, 0.02)
        centre = a + (b - a) * rng.uniform(0.1, 0.3)
        cuts = ((centre + along * band, along), (centre - along * band, -along))
        body.wear(Shell("collar", body.parts_of([neck]), (), cuts, owner=neck))
    if rng.random() < saddle and len(spine) >= 2:
        k = len(spine) // 2
        middle = np.asarray(body.positions[spine[k]])
        along = unit(body.positions[spine[k]] - body.positions[body.parents[spine[k]]])
        length = rng.uniform(0.06, 0.12)
        cuts = (
            (middle + along * length, along),
            (middle - along * length, -along),
            (middle - Y * rng.uniform(0.0, 0.04), -Y),
        )
        body.wear(
            Shell("saddle", body.parts_of([body.parents[spine[k]], spine[k]]), (), cuts, owner=spine[k])
        )
