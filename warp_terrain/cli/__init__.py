"""Command line: ``warp-terrain scene | evaluate | sweep | bench | map`` (a typer app).

One module per command group (``scene.py``, ``evaluate.py``: evaluate and bench, ``sweep.py``,
``map.py``),
each importing only :mod:`.common` (console, errors, scene loading); this module assembles them.

Examples::

    warp-terrain scene list
    warp-terrain evaluate ridge_and_crater --random 100000 -o results/evaluate.parquet
    warp-terrain sweep --scene flat_crater --routes 500 --steps 200 --out /tmp/sweep
"""

from __future__ import annotations

from enum import Enum
from typing import Annotated, Optional

import typer

from ..scene.model import RAY_BACKENDS
from .common import MESH, RAYS, console, fail, load_or_exit, quiet_warp
from .evaluate import bench_command, evaluate_command
from .map import map_command
from .scene import scene_app
from .sweep import sweep_command

__all__ = ["app", "console", "fail", "load_or_exit", "quiet_warp"]


#: ``--rays``: the choices of warp_terrain.scene.model.RAY_BACKENDS.
RayBackend = Enum("RayBackend", {b: b for b in RAY_BACKENDS}, type=str)


#: ``--up``: a mesh file's up axis.
UpAxis = Enum("UpAxis", {a: a for a in ("y", "z")}, type=str)

# rich_markup_mode=None: help text is plain text, so units such as [m] and [deg] (and
# typer's own [default: ...]) are printed, not read as rich markup tags.
app = typer.Typer(
    help="GPU-parallel batch terrain matching for tracked vehicles.",
    no_args_is_help=True,
    rich_markup_mode=None,
)
app.add_typer(scene_app, name="scene")
app.command("sweep")(sweep_command)
app.command("evaluate")(evaluate_command)
app.command("bench")(bench_command)
app.command("map")(map_command)


def _version(value: bool) -> None:
    if value:
        import warp as wp

        from .._version import __version__

        typer.echo(f"warp-terrain {__version__} (warp-lang {wp.__version__})")
        raise typer.Exit()


@app.callback()
def main(
    verbose: Annotated[
        bool,
        typer.Option("--verbose", "-v", help="show Warp's init banner and module-load lines"),
    ] = False,
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=_version, is_eager=True, help="print the version and exit"
        ),
    ] = False,
    rays: Annotated[
        RayBackend,
        typer.Option(
            help="how scenes answer vertical rays: auto = a heightfield lookup for scenes "
            "built from a height grid, else a BVH over the mesh; or force one"
        ),
    ] = RayBackend.auto,
    up: Annotated[
        Optional[UpAxis],  # noqa: UP045 (typer needs Optional on 3.10)
        typer.Option(
            help="mesh files: their up axis (z maps a Z-up (x, y, z) to (x, z, -y)); default y, "
            "refusing a mesh that looks Z-up"
        ),
    ] = None,
) -> None:
    """warp_terrain command line."""
    RAYS["backend"] = rays.value
    MESH["up"] = None if up is None else up.value
    quiet_warp(verbose)


if __name__ == "__main__":  # pragma: no cover
    app()
