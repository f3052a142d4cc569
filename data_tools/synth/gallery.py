"""A picture of generated assets: each mesh shaded by its skin weights, with the skeleton.

`python -m data_tools.synth.gallery OUT.png [--seed S] [--per-category N]` draws N assets of every
category (the picture in docs/synthetic_data.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from .generate import CATEGORIES, generate_asset

LIGHT = np.array([0.3, 0.5, 0.8])  # direction of the light that shades the faces


def skin_colors(weights: np.ndarray, faces: np.ndarray, seed: int = 0) -> np.ndarray:
    """RGB per face: the weight-blended colours of a random colour per joint."""
    palette = np.random.default_rng(seed).uniform(0.15, 0.95, size=(weights.shape[1], 3))
    return (weights @ palette)[faces].mean(1)


def draw_asset(ax, asset, light=LIGHT) -> None:
    """Draw one asset (metric frame, y up) on a 3D matplotlib axis, seen from the front."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    swap = [0, 2, 1]  # matplotlib's vertical axis is z
    vertices, joints = asset.vertices[:, swap], asset.rig.joints[:, swap]
    triangles = vertices[asset.faces]
    normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    shade = 0.45 + 0.55 * np.clip(normals @ (light / np.linalg.norm(light)), 0, 1)
    colors = skin_colors(asset.rig.weights, asset.faces) * shade[:, None]
    ax.add_collection3d(Poly3DCollection(triangles, facecolors=colors, linewidths=0, alpha=0.85))
    for child, parent in enumerate(asset.rig.parents):
        if parent >= 0:
            ax.plot(*joints[[parent, child]].T, color="black", linewidth=0.8)
    ax.scatter(*joints.T, color="red", s=3, depthshade=False)
    ax.set(xlim=(-0.5, 0.5), ylim=(-0.5, 0.5), zlim=(-0.5, 0.5))
    ax.set_box_aspect((1, 1, 1), zoom=1.25)
    ax.view_init(elev=15, azim=-60)
    ax.set_axis_off()
    worn = [asset.extra.get("pose"), asset.extra.get("clothing"), *asset.extra.get("accessories", [])]
    worn = ", ".join(str(w) for w in worn if w not in (None, "none", "rest"))
    ax.set_title(
        f"{asset.category} ({asset.extra.get('variant')}, {asset.rig.num_joints} j)\n{worn}", fontsize=6
    )


def render_gallery(out: Path, seed: int = 0, per_category: int = 2) -> Path:
    """Render `per_category` assets of every category to `out` (a PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(2.0 * len(CATEGORIES), 2.0 * per_category), dpi=110)
    for row in range(per_category):
        for col, category in enumerate(CATEGORIES):
            index = row * len(CATEGORIES) + col
            ax = fig.add_subplot(per_category, len(CATEGORIES), index + 1, projection="3d")
            draw_asset(ax, generate_asset(seed, index, category))
    fig.subplots_adjust(0, 0, 1, 0.95, 0, 0.05)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--per-category", type=int, default=2)
    args = parser.parse_args()
    print(render_gallery(args.out, args.seed, args.per_category))


if __name__ == "__main__":
    main()
