"""Picture of a route sweep: routes over the shaded terrain, coloured by max |pitch|, plus
histograms of max pitch, max roll and blocked steps.

matplotlib is imported only inside :func:`sweep_png`; the file is drawn with the Agg canvas.
"""

from __future__ import annotations

import os

import numpy as np

from .plot import draw_features, draw_terrain
from .scene import Scene
from .sweep import SweepResult

#: At most this many routes are drawn (an even subsample beyond, so the terrain stays visible),
#: and this many blocked marks; starts are dotted up to ``MAX_START_DOTS`` routes.
MAX_DRAWN_ROUTES = 1000
MAX_BLOCKED_MARKS = 4000
MAX_START_DOTS = 500


def sweep_png(
    scene: Scene,
    result: SweepResult,
    path: str | os.PathLike,
    *,
    resolution: int = 600,
    dpi: int = 110,
    title: str | None = None,
) -> None:
    """Write the sweep picture to ``path`` (PNG).

    Left: the terrain (``plot.draw_terrain``) with each route's recorded trajectory (start →
    final segment without one) coloured by its max |pitch|, starts as dots, blocked recorded
    steps of the drawn routes as red crosses (at most ``MAX_DRAWN_ROUTES`` routes, an even
    subsample, the steepest on top). Right: histograms of max |pitch|, max |roll| [deg] and blocked steps.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize

    n = len(result)
    pitch_deg = np.degrees(result.max_abs_pitch.astype(np.float64))
    roll_deg = np.degrees(result.max_abs_roll.astype(np.float64))
    fig = plt.figure(figsize=(15, 9), layout="constrained")
    grid = fig.add_gridspec(3, 2, width_ratios=(2.2, 1))
    ax = fig.add_subplot(grid[:, 0])
    draw_terrain(ax, scene, resolution=resolution, colorbar=False)
    draw_features(ax, scene.features, labels=False, color="0.15")

    drawn = np.arange(n)
    if n > MAX_DRAWN_ROUTES:
        drawn = np.linspace(0, n - 1, MAX_DRAWN_ROUTES).round().astype(int)
    drawn = drawn[np.argsort(pitch_deg[drawn], kind="stable")]  # steepest drawn last, on top
    traj = result.trajectory
    if traj is not None:
        xs = np.concatenate([result.start_cx[drawn, None], traj.cx[drawn]], axis=1)
        zs = np.concatenate([result.start_cz[drawn, None], traj.cz[drawn]], axis=1)
    else:
        xs = np.stack([result.start_cx[drawn], result.final_cx[drawn]], axis=1)
        zs = np.stack([result.start_cz[drawn], result.final_cz[drawn]], axis=1)
    segments = np.stack([xs, zs], axis=2)
    hi = float(np.percentile(pitch_deg, 99)) if n else 1.0
    norm = Normalize(0.0, max(hi, 1e-3))
    lines = LineCollection(segments, cmap="plasma", norm=norm, linewidths=0.9, alpha=0.9)
    lines.set_array(pitch_deg[drawn])
    ax.add_collection(lines)
    fig.colorbar(lines, ax=ax, label="max |pitch| of the route [deg]", shrink=0.7)
    if len(drawn) <= MAX_START_DOTS:
        ax.scatter(result.start_cx[drawn], result.start_cz[drawn], s=6, c="white", lw=0, zorder=3)
    if traj is not None and traj.blocked[drawn].any():
        r, t = np.nonzero(traj.blocked[drawn])
        r = drawn[r]
        if len(r) > MAX_BLOCKED_MARKS:
            keep = np.linspace(0, len(r) - 1, MAX_BLOCKED_MARKS).round().astype(int)
            r, t = r[keep], t[keep]
        ax.scatter(
            traj.cx[r, t],
            traj.cz[r, t],
            s=12,
            marker="x",
            c="red",
            lw=0.8,
            zorder=4,
            label="blocked (recorded steps)",
        )
        ax.legend(loc="upper right", fontsize=8)
    (x0, z0), (x1, z1) = scene.bounds
    ax.set_xlim(x0, x1)
    ax.set_ylim(z0, z1)
    ax.set_title(
        title
        or f"{scene.name}: {n:,} routes x {result.steps} steps (dt {result.dt:g} s, seed "
        f"{result.seed}), blocked {100 * result.blocked_fraction:.1f}%"
        + (f"; {len(drawn):,} routes drawn" if len(drawn) < n else "")
    )

    for row, (values, label, color) in enumerate(
        (
            (pitch_deg, "max |pitch| [deg]", "tab:purple"),
            (roll_deg, "max |roll| [deg]", "tab:orange"),
            (result.blocked_steps.astype(np.float64), "blocked steps", "tab:red"),
        )
    ):
        h = fig.add_subplot(grid[row, 1])
        finite = values[np.isfinite(values)]
        if len(finite):
            h.hist(finite, bins=50, color=color, alpha=0.85)
        h.set_xlabel(label)
        h.set_ylabel("routes")
        if row == 2 and len(finite) and finite.max() > 0:
            h.set_yscale("log")
    fig.savefig(os.fspath(path), dpi=dpi)
    plt.close(fig)
