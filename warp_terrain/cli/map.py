"""``warp-terrain map``: a mobility map of a scene (issue #17), registered on the app in cli.py.

Examples::

    warp-terrain map proving_ground --length 6.9 --width 3.4 --clearance 0.45 --max-pitch 30
    warp-terrain map ridge_and_crater --cell 0.5 --region -30 -30 30 30 --start -25 25 --out /tmp/m
    warp-terrain map flat_crater --length 6.9 --width 3.4 --clearance 0.45 \\
        --length 4.5 --width 2.4 --clearance 0.3          # two vehicle types: one map each
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.table import Table

from ..options import TableOptions
from .common import (
    EXIT_FAILURE,
    DemCell,
    console,
    fail,
    load_or_exit,
    option_flags,
    out_of_memory_fails,
    per_vehicle_fields,
    vehicle_flags,
)

#: The vehicle fields ``map`` takes as flags, one value per vehicle type (``--y-ref`` is the
#: map's own level, for every vehicle: ``mobility_map(y_ref=...)``).
MAP_VEHICLE_FIELDS = ("length", "width", "clearance", "max_pitch_deg", "max_roll_deg",
                      "override_diameter", "hull_height")  # fmt: skip


@option_flags(TableOptions)
@vehicle_flags(MAP_VEHICLE_FIELDS, per_vehicle=True)
def map_command(
    scene: Annotated[str, typer.Argument(help="bundled scene name or scene file")],
    vehicle: dict | None = None,  # the vehicle-field flags, by field (vehicle_flags)
    y_ref: Annotated[
        Optional[float],  # noqa: UP045 (typer needs Optional on 3.10)
        typer.Option(
            help="the level mapped, a world height [m] (SPEC §13: every pose reads the highest "
            "upward-facing surface at or below it + length / 2, e.g. a culvert's floor; "
            "default: the top surface)"
        ),
    ] = None,
    cell: Annotated[
        Optional[float],  # noqa: UP045
        typer.Option(
            help="lattice spacing [m] (default: a DEM's pixel, so the map overlays it pixel "
            "for pixel; else 1 m)"
        ),
    ] = None,
    dem_cell: DemCell = None,
    headings: Annotated[int, typer.Option(help="headings per cell, evenly spaced, 1..64")] = 16,
    region: Annotated[
        Optional[tuple[float, float, float, float]],  # noqa: UP045
        typer.Option(
            help="x0 z0 x1 z1: the world rectangle to map [m] (default: the scene; on a DEM "
            "snapped outward to the cells counted from its north-west corner)"
        ),
    ] = None,
    start: Annotated[
        Optional[tuple[float, float]],  # noqa: UP045
        typer.Option(help="x z: also the cells reachable from this start [m]"),
    ] = None,
    start_heading: Annotated[float, typer.Option(help="heading at --start [deg]")] = 0.0,
    device: Annotated[
        Optional[str],  # noqa: UP045
        typer.Option(help="Warp device: cpu, cuda:0, ... (default: CUDA if present, else cpu)"),
    ] = None,
    workers: Annotated[
        Optional[int],  # noqa: UP045
        typer.Option(help="CPU threads (default: all cores)"),
    ] = None,
    out: Annotated[Path, typer.Option(help="output folder")] = Path("results/map"),
    png: Annotated[bool, typer.Option(help="draw map.png")] = True,
    progress: Annotated[bool, typer.Option(help="show a progress bar")] = True,
    options: dict | None = None,  # the TableOptions flags, by field (option_flags)
) -> None:
    """Map where a vehicle can stand (and go) over a scene: OUT/map.png, a raster of every
    layer (for a georeferenced DEM scene OUT/map.vrt over one GeoTIFF per layer,
    OUT/map.<layer>.tif, on the DEM's pixel grid; else OUT/map.npz) and
    OUT/map_summary.parquet (share of the area per class and per cause)."""
    from ..checks import atomic_path, check_output_dir
    from ..mobility import (
        CAUSES,
        Vehicle,
        check_lattice,
        mobility_map,
        write_raster,
        write_summary,
    )

    # every option checked before the scene is built
    fields = per_vehicle_fields(vehicle)  # one dict of fields per vehicle type
    n = len(fields)
    try:
        vehicles = [Vehicle(**v) for v in fields]  # None: the field's default (a limit: off)
        if n > 1:  # "vehicle 0: 6.9 x 3.4 m, clearance 0.45 m", ...
            vehicles = [replace(v, name=f"vehicle {i}: {v.label}") for i, v in enumerate(vehicles)]
        check_lattice(cell, headings)
        table = TableOptions(**options)
        check_output_dir(out, "--out")
    except (ValueError, TypeError, OSError) as e:
        fail(str(e))
    t0 = time.perf_counter()
    sc = load_or_exit(scene, dem_cell)
    load_s = time.perf_counter() - t0
    try:
        t1 = time.perf_counter()
        with out_of_memory_fails("map a smaller --region, with a coarser --cell or fewer "
                                 "--headings, or on --device cpu"):  # fmt: skip
            maps = mobility_map(sc, vehicles, cell=cell, headings=headings, region=region,
                                device=device, options=table, workers=workers, y_ref=y_ref,
                                progress=progress)  # fmt: skip
            if start is not None:
                for m in maps:
                    m.reach(start, start_heading, device=device)
        map_s = time.perf_counter() - t1
    except (ValueError, TypeError) as e:
        fail(str(e))
    except OSError as e:
        fail(str(e), code=EXIT_FAILURE)
    written = []
    t2 = time.perf_counter()
    try:
        for i, m in enumerate(maps):
            stem = "map" if n == 1 else f"map_{i}"
            raster = write_raster(m, out / stem, sc)
            if raster.endswith(".vrt"):  # over one GeoTIFF a layer
                raster += f" (over {stem}.<layer>.tif)"
            written.append(raster)
            if png:
                from ..mobility_plot import map_png

                with atomic_path(out / f"{stem}.png") as tmp:
                    map_png(m, sc, tmp)
                written.append(str(out / f"{stem}.png"))
        written.append(write_summary(maps, out / "map_summary.parquet"))
    except OSError as e:
        fail(f"cannot write to --out {out}: {e}", code=EXIT_FAILURE)
    files_s = time.perf_counter() - t2

    g = maps[0].grid
    evaluations = g.cells * g.headings
    t = Table(title=f"mobility map of {sc.name} ({maps[0].provenance['device']})")
    t.add_column("", style="bold")
    for m in maps:
        t.add_column(m.vehicle.label, justify="right")
    t.add_row("cells x headings", *[f"{g.nz:,} x {g.nx:,} x {g.headings}"] * n)
    shares = [m.class_shares() for m in maps]
    for cls, label in (("GO", "GO"), ("PARTIAL", "partly GO"), ("NO_GO", "NO-GO")):
        t.add_row(f"{label} [% of area]", *[f"{s[cls]:.2%}" for s in shares])
    for cause in CAUSES:
        t.add_row(
            f"  cause {cause.name.lower().replace('_', ' ')} [%]",
            *[f"{(m.cause == cause).mean():.2%}" for m in maps],
        )
    if start is not None:
        t.add_row("reachable from start [%]", *[f"{m.reachable.mean():.2%}" for m in maps])
    t.add_row("evaluations/s", *[f"{evaluations / m.seconds['evaluate']:,.0f}" for m in maps])
    console.print(t)
    console.print(
        f"time: load {load_s:.1f} s, map {map_s:.1f} s, files {files_s:.1f} s; "
        f"wrote {', '.join(str(w) for w in written)}",
        highlight=False,
        soft_wrap=True,
    )
