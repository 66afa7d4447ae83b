"""Picture of a mobility map (:class:`warp_terrain.mobility.MobilityMap`), a true top view
(x right, z down the page, or easting/northing north up on a georeferenced scene:
:func:`warp_terrain.plot.top_view`).

Left: the terrain shaded in grey from the project's own rays (``plot.draw_terrain``), the
cells coloured GO / PARTIAL / NO-GO, the features outlined and labelled, and, after
``MobilityMap.reach``, the reachable cells' outline and the start pose. Right: the max |pitch|
over the legal headings [deg] with its colour bar (blank where no heading is legal).
matplotlib is imported only inside :func:`map_png` (Agg canvas, no pyplot).
"""

from __future__ import annotations

import math
import os

import numpy as np

from .mobility import MapClass
from .plot import draw_features, draw_objects, draw_terrain, page_xy, top_view
from .vehicle import FIELDS, LIMIT_FIELDS

#: Colour of each class (RGB) and its legend label.
CLASS_STYLE = {
    "GO": ((0.10, 0.65, 0.25), "GO (every heading legal)"),
    "PARTIAL": ((0.98, 0.75, 0.10), "partly GO (some headings)"),
    "NO_GO": ((0.85, 0.10, 0.10), "NO-GO (no heading legal)"),
}
#: Opacity of the class colours over the shaded terrain.
CLASS_ALPHA = 0.55
#: Colour of the reachable outline and the start.
REACH_COLOR = "#1f3fbf"


def map_png(
    m,
    scene,
    path: str | os.PathLike,
    *,
    resolution: int = 500,
    dpi: int = 100,
    title: str | None = None,
    labels: bool = True,
) -> None:
    """Write the picture of map ``m`` (over ``scene``) to ``path`` (PNG, ~0.2-0.5 MB)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.colors import Normalize
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    g = m.grid
    bounds = g.bounds
    (x0, z0), (x1, z1) = bounds
    (left, right), (bottom, top) = page_xy(scene, [x0, x1], [z1, z0])
    extent = (left, right, bottom, top)  # row 0 (smallest z) at the top of the page
    north_up = scene.crs is not None  # easting/northing axes (plot.page_xy)
    aspect = (z1 - z0) / (x1 - x0)
    fig = Figure(figsize=(14.0, max(4.5, min(12.0, 6.2 * aspect + 1.4))), dpi=dpi)
    FigureCanvasAgg(fig)
    ax, axp = fig.subplots(1, 2)

    cls = m.map_class
    rgba = np.zeros((*cls.shape, 4))
    for c in MapClass:
        rgba[cls == c, :3] = CLASS_STYLE[c.name][0]
    rgba[..., 3] = CLASS_ALPHA
    pitch = m.max_abs_pitch_deg.astype(np.float64)
    finite = np.isfinite(pitch)
    hi = float(np.nanmax(pitch)) if finite.any() else 1.0
    norm = Normalize(0.0, max(hi, 1e-3))
    for a in (ax, axp):
        draw_terrain(a, scene, resolution=resolution, bounds=bounds, cmap="gray",
                     colorbar=False, exaggeration=2.0)  # fmt: skip
    ax.imshow(rgba, origin="upper", extent=extent, interpolation="nearest")
    im = axp.imshow(np.ma.masked_invalid(pitch), origin="upper", extent=extent, cmap="viridis",
                    norm=norm, interpolation="nearest", alpha=0.85)  # fmt: skip
    fig.colorbar(im, ax=axp, label="max |pitch| over legal headings [deg]", shrink=0.8, pad=0.02)
    for a in (ax, axp):
        inside = [f for f in scene.features if _near(f, bounds)]
        if len(inside) == len(scene.features):
            draw_features(a, scene.features, labels=labels, north_up=north_up)
        else:  # a region: its features, labelled by their numbers in the scene
            _draw_some(a, scene.features, inside, labels, north_up)
        draw_objects(a, scene.objects, bounds, north_up=north_up)
        top_view(a, bounds, scene.crs, scene.crs_unit_m)

    handles = [Patch(fc=(*rgb, CLASS_ALPHA), ec="none", label=f"{label}: {share:.1%}")
               for (rgb, label), share in zip(CLASS_STYLE.values(),
                                              m.class_shares().values(), strict=True)]  # fmt: skip
    if m.reachable is not None:
        s = m.reach_start
        if m.reachable.any():
            ax.contour(*page_xy(scene, g.xs, g.zs), m.reachable.astype(float), levels=[0.5],
                       colors=REACH_COLOR, linewidths=1.2)  # fmt: skip
        L = 0.04 * max(x1 - x0, z1 - z0)
        psi = math.radians(g.headings_deg[s["heading_index"]])
        start = page_xy(scene, s["x"], s["z"])
        ax.annotate(
            "",
            page_xy(scene, s["x"] + L * math.cos(psi), s["z"] + L * math.sin(psi)),
            start,
            arrowprops=dict(arrowstyle="->", color=REACH_COLOR, lw=1.5),
        )
        ax.plot(*start, "o", color=REACH_COLOR, ms=5)
        share = float(m.reachable.mean())
        handles.append(Line2D([], [], color=REACH_COLOR, marker="o", ms=4,
                              label=f"reachable from the start: {share:.1%}"))  # fmt: skip
    ax.legend(handles=handles, loc="upper left", fontsize=8, framealpha=0.85)
    v = m.vehicle
    limits = limits_label(v)
    ax.set_title(
        title
        if title is not None
        else f"{scene.name}: {v.label}{', ' + limits if limits else ''}\n"
        f"{g.nz} x {g.nx} cells of {g.cell:g} m x {g.headings} headings",
        fontsize=10,
    )
    axp.set_title("max |pitch| over the legal headings (blank: none legal)", fontsize=10)
    fig.tight_layout()
    fig.savefig(os.fspath(path))


def limits_label(v) -> str:
    """The limits of vehicle ``v`` that are on, for a title: ``pitch <= 8 deg, roll <= 12 deg``
    ("" when all are off)."""
    on = [k for k in LIMIT_FIELDS if not FIELDS[k].is_off(np.float64(getattr(v, k)))]
    return ", ".join(
        f"{k.removeprefix('max_').removesuffix('_deg')} <= {getattr(v, k):g} {FIELDS[k].unit}"
        for k in on
    )


def _near(f, bounds) -> bool:
    """Does feature ``f``'s centre lie inside ``bounds`` (with a margin of its size)?"""
    (x0, z0), (x1, z1) = bounds
    r = getattr(f, "radius", None) or max(f.half_extents())
    return x0 - r <= f.cx <= x1 + r and z0 - r <= f.cz <= z1 + r


def _draw_some(ax, features, inside, labels, north_up=False) -> None:
    """Outline the features of ``inside`` labelled by their index in ``features``
    (``north_up``: see :func:`warp_terrain.plot.draw_features`)."""
    import matplotlib.patheffects as pe

    ids = {id(f): i for i, f in enumerate(features)}
    draw_features(ax, inside, labels=False, north_up=north_up)
    if labels:
        for f in inside:
            ax.annotate(str(ids[id(f)]), (f.cx, -f.cz if north_up else f.cz), fontsize=6, ha="center", va="center",
                        path_effects=[pe.withStroke(linewidth=1.5, foreground="white")])  # fmt: skip
