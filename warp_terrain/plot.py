"""Pictures of scenes: a shaded top view of the terrain with the features outlined and the
objects drawn (obstacles filled, trees as dots).

Every picture is a true top view of the right-handed Y-up frame: x to the right, **z down the
page** (+Y toward the viewer), so headings (from +X toward +Z) turn clockwise on the page.
:func:`top_view` sets that up on an ``Axes``. On a georeferenced scene (``scene.crs``: a DEM)
the axes are easting and northing [m] instead, north up, with plain tick labels (no offset):
the page point of world ``(x, z)`` is ``(x, -z)`` (:func:`page_xy`), the same picture.

The drawing functions take a matplotlib ``Axes`` so later pictures (sweeps, trajectories) can
draw the terrain underneath their own layers::

    fig = Figure(); FigureCanvasAgg(fig); ax = fig.add_subplot()
    draw_terrain(ax, scene)          # shaded heights, axes in metres, z down the page
    draw_features(ax, scene.features)
    ax.plot(route_x, route_z)

Heights come from the project's own vertical rays (:func:`warp_terrain.ray_heights`), shading
from matplotlib's ``LightSource``. matplotlib is imported only inside the functions; files are
drawn with the Agg canvas (no pyplot).
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from .checks import shown
from .gis import crs_label, crs_unit_of, easting_northing, unit_label
from .rays import ray_heights
from .scene.kinds import Feature, kind_of
from .scene.objects import object_boxes

#: A tree is drawn as a disc of its stem diameter at the picture's scale where that is at least
#: this many points across; smaller (a large area, a thin stem) it is a dot this size.
MIN_TREE_POINTS = 1.5


def sample_heights(
    scene, *, resolution: int = 800, bounds=None, device: str | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Heights on a regular grid by the project's vertical rays (highest surface, NaN off the
    mesh), on ``device`` (default: CUDA if present, else CPU).

    Returns ``(xs (nx,), zs (nz,), H (nz, nx))``; the longer side of ``bounds`` (default: the
    scene's) gets ``resolution`` samples, pixel centres.
    """
    if isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer)):
        raise TypeError(f"resolution must be an integer, got {shown(resolution)}")
    if resolution < 2:
        raise ValueError(f"resolution must be >= 2, got {shown(resolution)}")
    (x0, z0), (x1, z1) = bounds if bounds is not None else scene.bounds
    step = max(x1 - x0, z1 - z0) / resolution
    nx, nz = max(2, round((x1 - x0) / step)), max(2, round((z1 - z0) / step))
    xs = x0 + (np.arange(nx) + 0.5) * (x1 - x0) / nx
    zs = z0 + (np.arange(nz) + 0.5) * (z1 - z0) / nz
    gx, gz = np.meshgrid(xs, zs)
    H = ray_heights(scene, np.stack([gx.ravel(), gz.ravel()], 1), device=device)
    return xs, zs, H.reshape(nz, nx).astype(np.float64)


def page_xy(scene, x, z) -> tuple[np.ndarray, np.ndarray]:
    """Page (data) coordinates of world ``(x, z)`` [m] in a picture of ``scene``: ``(x, z)``,
    or ``(easting, northing) = (x, -z)`` on a georeferenced scene (float64 arrays)."""
    if getattr(scene, "crs", None) is None:
        return np.asarray(x, np.float64), np.asarray(z, np.float64)

    return easting_northing(x, z, crs_unit_of(scene))


def top_view(ax, bounds, crs: str | None = None, unit_m: float = 1.0) -> None:
    """Limits, labels and aspect of a true top view of the Y-up frame on ``ax``: x right, z
    down the page, metres; ``bounds`` world ``((x0, z0), (x1, z1))`` [m]. With a ``crs`` (a
    georeferenced scene's, drawn in :func:`page_xy` coordinates): easting right, northing
    up (north up), in the CRS's unit of ``unit_m`` metres (``scene.crs_unit_m``), tick labels
    plain, without an offset."""
    (x0, z0), (x1, z1) = bounds
    if crs is None:
        ax.set_xlim(x0, x1)
        ax.set_ylim(z1, z0)  # z grows down the page
        ax.set_xlabel("x [m]")
        ax.set_ylabel("z [m] (down the page: top view, Y up)")
    else:
        (e0, e1), (n1, n0) = easting_northing([x0, x1], [z0, z1], unit_m)
        ax.set_xlim(e0, e1)
        ax.set_ylim(n0, n1)  # northing = -z grows up the page: the same top view
        unit = unit_label(unit_m)
        ax.set_xlabel(f"easting [{unit}] ({crs_label(crs)})")
        ax.set_ylabel(f"northing [{unit}]")
        ax.ticklabel_format(useOffset=False, style="plain")
    ax.set_aspect("equal")


def draw_terrain(
    ax,
    scene,
    *,
    resolution: int = 800,
    bounds=None,
    cmap: str = "terrain",
    exaggeration: float = 3.0,
    colorbar: bool = True,
    device: str | None = None,
):
    """Draw the scene's heights on ``ax`` as a top view (:func:`top_view`). Returns the image.

    Colour is height (``cmap``), shaded by ``matplotlib.colors.LightSource`` (light from the
    upper left of the page, heights scaled by ``exaggeration``); off-mesh samples are left
    blank. ``colorbar``: a height colour bar beside ``ax``.
    """
    import matplotlib
    import matplotlib.cm as cm
    from matplotlib.colors import LightSource, Normalize

    xs, zs, H = sample_heights(scene, resolution=resolution, bounds=bounds, device=device)
    dx, dz = xs[1] - xs[0], zs[1] - zs[0]
    finite = np.isfinite(H)
    lo, hi = (float(np.nanmin(H)), float(np.nanmax(H))) if finite.any() else (0.0, 1.0)
    norm = Normalize(lo, hi if hi > lo else lo + 1.0)
    # Row 0 (the smallest z) is the top of the page, as LightSource assumes.
    rgba = LightSource(azdeg=315, altdeg=45).shade(
        np.where(finite, H, lo), cmap=matplotlib.colormaps[cmap], norm=norm,
        vert_exag=exaggeration, dx=dx, dy=dz, blend_mode="soft",
    )  # fmt: skip
    rgba[..., 3] = finite
    (left, right), (bottom, top) = page_xy(
        scene, [xs[0] - dx / 2, xs[-1] + dx / 2], [zs[-1] + dz / 2, zs[0] - dz / 2]
    )  # row 0 (the smallest z, the most northing) at the top of the page
    im = ax.imshow(rgba, origin="upper", extent=(left, right, bottom, top), interpolation="nearest")
    top_view(ax, ((xs[0] - dx / 2, zs[0] - dz / 2), (xs[-1] + dx / 2, zs[-1] + dz / 2)),
             scene.crs, scene.crs_unit_m)  # fmt: skip
    if colorbar:
        sm = cm.ScalarMappable(norm=norm, cmap=cmap)
        ax.figure.colorbar(sm, ax=ax, label="height y [m]", shrink=0.75, pad=0.02)
    return im


def draw_features(
    ax,
    features: Sequence[Feature],
    *,
    labels: bool = True,
    color: str = "k",
    north_up: bool = False,
) -> None:
    """Outline every feature by its kind's ``outlines`` (ridges: footprint and top rectangles;
    craters: Rc circle, rim dashed) on ``ax``, labelled by their index in governing order; ``north_up``: in easting/northing
    page coordinates (a georeferenced scene's picture, :func:`page_xy`)."""
    import matplotlib.patheffects as pe
    from matplotlib.patches import Circle, Polygon

    flip = np.array([1.0, -1.0 if north_up else 1.0])
    for i, f in enumerate(features):
        centre = (f.cx, f.cz * flip[1])
        for shape, dashed in kind_of(f).outlines(f):
            style = {"fill": False, "ec": color, "lw": 0.5 if dashed else 0.8}
            if dashed:
                style["ls"] = "--"
            if isinstance(shape, tuple):  # a circle (cx, cz, radius)
                ax.add_patch(Circle((shape[0], shape[1] * flip[1]), shape[2], **style))
            else:
                ax.add_patch(Polygon(shape * flip, closed=True, **style))
        if labels:
            ax.annotate(
                str(i),
                centre,
                fontsize=6,
                ha="center",
                va="center",
                color=color,
                path_effects=[pe.withStroke(linewidth=1.5, foreground="white")],
            )


def draw_objects(ax, objects, bounds, *, north_up: bool = False, color: str = "0.25") -> None:
    """Draw the SPEC §12 objects (an ``ObjectsHost``, world) whose box meets ``bounds``
    ``((x0, z0), (x1, z1))`` [m] on ``ax``: obstacles as filled polygons (one
    ``PolyCollection``), trees as dots (one ``scatter``) of their stem diameter at the scale
    the axes give ``bounds`` (at least :data:`MIN_TREE_POINTS` across). ``north_up``: in
    easting/northing page coordinates (:func:`page_xy`)."""
    from matplotlib.collections import PolyCollection

    if len(objects) == 0:
        return
    (x0, z0), (x1, z1) = bounds
    b = object_boxes(objects)
    near = (b[:, 0] <= x1) & (b[:, 2] >= x0) & (b[:, 1] <= z1) & (b[:, 3] >= z0)
    flip = np.array([1.0, -1.0 if north_up else 1.0])
    kind = objects.kind
    obstacle = near[kind == 0]
    if obstacle.any():
        rings = np.split(objects.ring_xz * flip, objects.ring_start[1:-1])
        shown_rings = [r for r, keep in zip(rings, obstacle, strict=True) if keep]
        ax.add_collection(PolyCollection(shown_rings, facecolors=color, edgecolors="k",
                                         linewidths=0.3, alpha=0.8, zorder=2))  # fmt: skip
    tree = near[kind == 1]
    if tree.any():
        box = ax.get_position()
        points_per_m = 72.0 * min(
            ax.figure.get_figwidth() * box.width / max(x1 - x0, 1e-9),
            ax.figure.get_figheight() * box.height / max(z1 - z0, 1e-9),
        )
        size = np.maximum(objects.stem_diameter[tree] * points_per_m, MIN_TREE_POINTS)
        xz = objects.tree_xz[tree] * flip
        ax.scatter(xz[:, 0], xz[:, 1], s=size**2, c="darkgreen", lw=0, zorder=2)


def scene_png(
    scene,
    path: str | os.PathLike,
    *,
    resolution: int = 800,
    bounds=None,
    labels: bool = True,
    title: str | None = None,
    dpi: int = 150,
    figsize: tuple[float, float] = (8.0, 7.0),
) -> None:
    """Write a shaded top view of ``scene`` with its features outlined and numbered to ``path``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=dpi)
    FigureCanvasAgg(fig)  # the Agg backend, without touching pyplot's global state
    ax = fig.add_subplot()
    draw_terrain(ax, scene, resolution=resolution, bounds=bounds)
    draw_features(ax, scene.features, labels=labels, north_up=scene.crs is not None)
    shown_bounds = bounds if bounds is not None else scene.bounds
    draw_objects(ax, scene.objects, shown_bounds, north_up=scene.crs is not None)
    top_view(ax, shown_bounds, scene.crs, scene.crs_unit_m)
    objects = f", {scene.objects_text}" if len(scene.objects) else ""
    ax.set_title(
        title
        if title is not None
        else f"{scene.name}: {scene.size_text}, {len(scene.features)} features{objects}"
    )
    fig.tight_layout()
    fig.savefig(os.fspath(path))
