"""Pictures of skeletons: predicted against ground truth over the shape, in two views.

Used for the per-epoch validation picture, the `rig` preview and the `evaluate` gallery.
"""

from __future__ import annotations

import io

import numpy as np

# (horizontal axis, vertical axis, title) of each view; y is up in the metric frame
VIEWS = ((0, 1, "front"), (2, 1, "side"))


def _draw_skeleton(ax, joints, parents, u, v, color, label):
    from matplotlib.collections import LineCollection

    joints, parents = np.asarray(joints), np.asarray(parents)
    children = np.flatnonzero(parents >= 0)
    # one collection for all bones: an artist per bone made the preview a third of `rig`'s writing
    bones = np.stack([joints[parents[children]], joints[children]], axis=1)[:, :, [u, v]]  # (B, 2, 2)
    ax.add_collection(LineCollection(bones, colors=color, linewidths=1.5))
    if len(joints):
        ax.scatter(joints[:, u], joints[:, v], s=12, color=color, label=label, zorder=3)


def skeleton_figure(points, skeletons, titles=None):
    """A matplotlib figure: one row per shape, one column per view.

    `points` is a list of [N, 3] arrays (one per shape, or triangles' vertices of a mesh);
    `skeletons` a list (one per shape) of dicts label -> (joints [K, 3], parents [K]); the first
    label is drawn red, the second green.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = ("tab:red", "tab:green", "tab:blue")
    rows = len(points)
    fig, axes = plt.subplots(rows, len(VIEWS), figsize=(3.2 * len(VIEWS), 3.2 * rows), squeeze=False)
    for row, (cloud, labelled) in enumerate(zip(points, skeletons)):
        cloud = np.asarray(cloud)
        for col, (u, v, view) in enumerate(VIEWS):
            ax = axes[row][col]
            ax.scatter(cloud[:, u], cloud[:, v], s=1, color="0.75", zorder=1)
            for color, (label, (joints, parents)) in zip(colors, labelled.items()):
                _draw_skeleton(ax, joints, parents, u, v, color, label)
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            title = view if titles is None else f"{titles[row]} ({view})"
            ax.set_title(title, fontsize=8)
        if row == 0:
            axes[0][0].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    return fig


def figure_to_png(fig, path=None, dpi: int = 90) -> bytes:
    """PNG bytes of a figure (also written to `path` when given); the figure is closed."""
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    plt.close(fig)
    data = buffer.getvalue()
    if path is not None:
        with open(path, "wb") as file:
            file.write(data)
    return data
