"""Picture of a route sweep: a sample of the routes over the shaded terrain (a top view, z down
the page, or easting/northing north up on a georeferenced scene:
:func:`warp_terrain.plot.top_view`), coloured by max |pitch|, with a height colour bar;
histograms of max pitch and max roll, and the blocked steps by cause.

matplotlib is imported only inside :func:`sweep_png`; the file is drawn with the Agg canvas
(no pyplot). The default picture is about 0.7 MB.
"""

from __future__ import annotations

import os

import numpy as np

from .plot import draw_features, draw_objects, draw_terrain, page_xy, top_view
from .scene import Scene
from .sweep import BLOCKED_BY_CAUSE, SweepResult

#: At most this many routes are drawn (an even subsample beyond, so the terrain stays visible),
#: and this many blocked marks; starts are dotted up to ``MAX_START_DOTS`` drawn routes.
MAX_DRAWN_ROUTES = 300
MAX_BLOCKED_MARKS = 1500
MAX_START_DOTS = 300

#: Bar label and colour of each blocked-step cause (``BLOCKED_BY_CAUSE``'s columns).
CAUSE_STYLE = {
    "blocked_belly_strike": ("belly strike", "tab:red"),
    "blocked_too_steep": ("too steep", "tab:orange"),
    "blocked_no_ground": ("no ground\n(off the map)", "tab:gray"),
    "blocked_collision": ("collision\n(objects, routes)", "tab:brown"),
    "blocked_headroom": ("headroom\n(a roof)", "tab:purple"),
}


def sweep_png(
    scene: Scene,
    result: SweepResult,
    path: str | os.PathLike,
    *,
    resolution: int = 600,
    dpi: int = 100,
    title: str | None = None,
) -> None:
    """Write the sweep picture to ``path`` (PNG).

    Left: the terrain (``plot.draw_terrain``, with a height colour bar) and, thin and
    translucent, each drawn route's recorded trajectory (start → final segment without one)
    coloured by its max |pitch|; starts as dots, blocked recorded steps as red crosses (at
    most ``MAX_DRAWN_ROUTES`` routes, an even subsample, the steepest on top). Right:
    histograms of max |pitch|, max |roll| [deg] and the blocked steps by cause.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import LineCollection
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure

    n = len(result)
    pitch_deg = np.degrees(result.max_abs_pitch.astype(np.float64))
    roll_deg = np.degrees(result.max_abs_roll.astype(np.float64))
    fig = Figure(figsize=(14, 9), dpi=dpi)
    FigureCanvasAgg(fig)  # the Agg backend, without pyplot (whose import alone takes ~1 s)
    grid = fig.add_gridspec(
        3, 2, width_ratios=(2.1, 1), left=0.06, right=0.97, top=0.93, bottom=0.04, wspace=0.12,
        hspace=0.45,
    )  # fmt: skip
    ax = fig.add_subplot(grid[:, 0])
    draw_terrain(ax, scene, resolution=resolution)
    north_up = scene.crs is not None  # easting/northing axes (plot.page_xy)
    draw_features(ax, scene.features, labels=False, color="0.15", north_up=north_up)
    draw_objects(ax, scene.objects, scene.bounds, north_up=north_up)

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
    xs, zs = page_xy(scene, xs, zs)
    hi = float(np.percentile(pitch_deg, 99)) if n else 1.0
    norm = Normalize(0.0, max(hi, 1e-3))
    lines = LineCollection(
        np.stack([xs, zs], axis=2), cmap="plasma", norm=norm, linewidths=0.6, alpha=0.55
    )
    lines.set_array(pitch_deg[drawn])
    ax.add_collection(lines)
    fig.colorbar(
        lines, ax=ax, label="max |pitch| of the route [deg]", orientation="horizontal",
        shrink=0.6, pad=0.07, aspect=40,
    )  # fmt: skip
    if len(drawn) <= MAX_START_DOTS:
        ax.scatter(*page_xy(scene, result.start_cx[drawn], result.start_cz[drawn]), s=5,
                   c="white", lw=0, zorder=3)  # fmt: skip
    if traj is not None and traj.blocked[drawn].any():
        r, t = np.nonzero(traj.blocked[drawn])
        r = drawn[r]
        if len(r) > MAX_BLOCKED_MARKS:
            keep = np.linspace(0, len(r) - 1, MAX_BLOCKED_MARKS).round().astype(int)
            r, t = r[keep], t[keep]
        ax.scatter(*page_xy(scene, traj.cx[r, t], traj.cz[r, t]), s=10, marker="x", c="red",
                   lw=0.6, zorder=4, label="blocked (recorded steps of drawn routes)")  # fmt: skip
        ax.legend(loc="upper right", fontsize=8)
    top_view(ax, scene.bounds, scene.crs, scene.crs_unit_m)
    ax.set_title(
        title
        or f"{scene.name}: {n:,} routes x {result.steps} steps (dt {result.dt:g} s, seed "
        f"{result.seed}),\nblocked {100 * result.blocked_fraction:.2f} % of steps"
        + (f"; {len(drawn):,} routes drawn" if len(drawn) < n else ""),
        fontsize=10,
    )

    for row, (values, label, color) in enumerate(
        (
            (pitch_deg, "max |pitch| [deg]", "tab:purple"),
            (roll_deg, "max |roll| [deg]", "tab:orange"),
        )
    ):
        h = fig.add_subplot(grid[row, 1])
        finite = values[np.isfinite(values)]
        if len(finite):
            h.hist(finite, bins=50, color=color, alpha=0.85)
        h.set_xlabel(label)
        h.set_ylabel("routes")

    b = fig.add_subplot(grid[2, 1])
    total = max(result.route_steps, 1)
    counts = [int(getattr(result, k).sum(dtype=np.int64)) for k in BLOCKED_BY_CAUSE]
    labels, colors = zip(*(CAUSE_STYLE[k] for k in BLOCKED_BY_CAUSE), strict=True)
    bars = b.bar(labels, counts, color=colors)
    b.bar_label(bars, [f"{c:,}\n{100 * c / total:.3g} %" for c in counts], fontsize=8)
    b.set_ylabel("blocked steps")
    b.set_title("blocked steps by cause (% of steps tried)", fontsize=9)
    b.margins(y=0.35)
    b.tick_params(axis="x", labelsize=8)
    fig.savefig(os.fspath(path))
