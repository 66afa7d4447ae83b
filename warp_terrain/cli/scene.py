"""``warp-terrain scene list | show | export``.

Examples::

    warp-terrain scene list
    warp-terrain scene show proving_ground --png proving_ground.png
    warp-terrain scene export ridge_and_crater ridge_and_crater.obj
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.table import Table

from ..gis import crs_label, easting_northing, unit_label
from .common import EXIT_FAILURE, LoadCell, console, fail, load_or_exit

scene_app = typer.Typer(
    help="Scenes: list the bundled ones, show or export one.",
    no_args_is_help=True,
    rich_markup_mode=None,
)


def _fmt(v: object) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def _coord(v: float) -> str:
    """A map coordinate [m] in full (``4100640``, ``512005.5``; ``:g`` would print
    ``4.10064e+06``)."""
    return f"{float(v):.3f}".rstrip("0").rstrip(".")


def summary_tables(
    scene, build_s: float | None = None, max_features: int | None = None
) -> tuple[Table, Table]:
    """Rich tables: the scene summary and its features in governing order."""
    (x0, z0), (x1, z1) = scene.bounds
    t = Table(title=f"scene {scene.name}", show_header=False)
    t.add_column("", style="bold")
    t.add_column("")
    if scene.has_mesh:
        t.add_row("vertices", f"{len(scene.vertices):,}")
        t.add_row("triangles", f"{len(scene.faces):,}")
    else:
        t.add_row("mesh", scene.size_text)
    if scene.crs is None:
        t.add_row("bounds x [m]", f"[{x0:g}, {x1:g}]")
        t.add_row("bounds z [m]", f"[{z0:g}, {z1:g}]")
    else:  # georeferenced: in the CRS's unit (warp_terrain.gis)
        (e0, e1), (n0, n1) = easting_northing([x0, x1], [z1, z0], scene.crs_unit_m)
        unit = unit_label(scene.crs_unit_m)
        t.add_row("crs", crs_label(scene.crs))
        t.add_row(f"easting [{unit}]", f"[{_coord(e0)}, {_coord(e1)}]")
        t.add_row(f"northing [{unit}]", f"[{_coord(n0)}, {_coord(n1)}]")
    y0 = scene.local_origin[1]
    t.add_row("height y [m]", f"[{scene.y_range[0] + y0:g}, {scene.y_range[1] + y0:g}]")
    t.add_row("ray top [m]", f"{scene.top:g}")
    if scene.terrain is not None:
        t.add_row("terrain", str(scene.terrain.get("kind")))
    t.add_row("rays", scene.rays)
    counts = {k: sum(f.kind == k for f in scene.features) for k in ("ridge", "crater", "culvert")}
    t.add_row(
        "features",
        f"{len(scene.features)} ({counts['ridge']} ridges, {counts['crater']} craters, "
        f"{counts['culvert']} culverts)",
    )
    t.add_row("objects", scene.objects_text)
    t.add_row("levels", levels_text(scene))  # SPEC §13
    if build_s is not None:
        t.add_row("build [s]", f"{build_s:.2f}")
    ft = Table(title="features (governing order)")
    at = ("cx", "cz") if scene.crs is None else ("easting", "northing")
    for col in ("#", "kind", *at, "size", "height / depth", "yaw / rim"):
        ft.add_column(col, justify="right" if col not in ("kind", "size") else "left")
    shown = scene.features if max_features is None else scene.features[:max_features]
    if len(shown) < len(scene.features):
        ft.caption = f"... and {len(scene.features) - len(shown)} more"
    for i, f in enumerate(shown):
        if f.kind in ("ridge", "culvert"):
            size = f"top {f.top_length:g}x{f.top_width:g}, runs {f.side_run:g}/{f.end_run:g}"
            if f.kind == "culvert":
                size += f", tunnel {f.tunnel_width:g}x{f.tunnel_height:g}"
            hd = (
                f"H {f.height:g} (base {f.y_base:.3f})"
                if f.y_base is not None
                else f"H {f.height:g}"
            )
            extra = f"{f.yaw_deg:g} deg"
        else:
            size = f"Rc {f.radius:g}"
            hd = f"D {f.depth:g}"
            extra = f"{f.rim_height:g} x {f.rim_width:g}" if f.rim_height > 0 else "-"
        pos = (
            (_fmt(float(f.cx)), _fmt(float(f.cz)))
            if scene.crs is None
            else tuple(_coord(float(v)) for v in easting_northing(f.cx, f.cz, scene.crs_unit_m))
        )
        ft.add_row(str(i), f.kind, *pos, size, hd, extra)
    return t, ft


def levels_text(scene) -> str:
    """What stacks surfaces in ``scene`` (SPEC §13): its culverts (index and roof height,
    world) and whether its base mesh has overhangs (``surface_mesh.has_overhangs``: a
    downward face with an upward one below it), or "one (no culvert, no overhang)"."""
    parts = []
    for i, f in enumerate(scene.features):
        if f.kind == "culvert" and f.y_base is not None:
            parts.append(f"culvert #{i} (roof {f.y_base + f.tunnel_height:g} m)")
    if scene.overhangs:
        parts.append("mesh overhangs (downward faces above upward ones)")
    return "; ".join(parts) if parts else "one (no culvert, no overhang)"


@scene_app.command("list")
def list_scenes() -> None:
    """List the bundled scenes."""
    from ..scene.io import bundled_scenes, parse_toml, resolve

    t = Table(title="bundled scenes")
    t.add_column("name", style="bold")
    t.add_column("description")
    for name in bundled_scenes():
        doc = parse_toml(resolve(name).read_text(encoding="utf-8"), name)
        t.add_row(name, str(doc.get("description", "")))
    console.print(t)


@scene_app.command("show")
def show(
    name_or_path: Annotated[str, typer.Argument(help="bundled scene name or TOML scene file")],
    png: Annotated[
        Optional[Path],  # noqa: UP045 (typer needs Optional on 3.10)
        typer.Option("--png", help="write a shaded top view here"),
    ] = None,
    resolution: Annotated[
        int, typer.Option(help="samples along the longer side of the picture")
    ] = 800,
    max_features: Annotated[int, typer.Option(help="rows of the feature table to print")] = 40,
    cell: LoadCell = None,
) -> None:
    """Print a scene's summary (triangles, bounds, features); optionally draw it to a PNG."""
    from ..checks import atomic_path, check_output_file

    if png is not None:
        try:  # before any work: a bad --png is bad input
            check_output_file(png, "--png")
        except OSError as e:
            fail(e)
    t0 = time.perf_counter()
    scene = load_or_exit(name_or_path, cell)
    build_s = time.perf_counter() - t0
    summary, features = summary_tables(scene, build_s, max_features)
    console.print(summary)
    if scene.features:
        console.print(features)
    if png is not None:
        from ..plot import scene_png

        try:
            with atomic_path(png) as tmp:
                scene_png(scene, tmp, resolution=resolution)
        except ValueError as e:
            fail(e)
        except OSError as e:
            fail(f"cannot write --png {png}: {e}", code=EXIT_FAILURE)
        console.print(f"wrote {png}")


@scene_app.command("export")
def export(
    name_or_path: Annotated[str, typer.Argument(help="bundled scene name or TOML scene file")],
    out: Annotated[
        Path, typer.Argument(help="output mesh; format by extension (obj, ply, stl, glb)")
    ],
    cell: LoadCell = None,
) -> None:
    """Write a scene's mesh in any format trimesh writes (Y up)."""
    from ..checks import check_output_file

    try:
        check_output_file(out, "OUT")
    except OSError as e:
        fail(e)
    scene = load_or_exit(name_or_path, cell)
    try:
        scene.export(out)
    except ValueError as e:
        fail(e)
    except OSError as e:
        fail(e, code=EXIT_FAILURE)
    console.print(f"wrote {out} ({scene.size_text})")
