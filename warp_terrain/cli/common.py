"""What every command shares: the console, Warp's quiet start, one-line errors, scene loading."""

from __future__ import annotations

from typing import Annotated, Optional

import typer
from rich.console import Console

console = Console()


def quiet_warp(verbose: bool = False) -> None:
    """Initialise Warp; unless ``verbose``, without its banner, module-load lines or the CUDA
    driver warning of machines without a GPU (a C-level write to stderr, silenced here)."""
    import os
    import sys

    import warp as wp

    wp.config.log_level = wp.LOG_INFO if verbose else wp.LOG_WARNING
    if verbose:
        wp.init()
        return
    sys.stderr.flush()
    saved = os.dup(2)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            try:
                wp.init()
            finally:
                os.dup2(saved, 2)
    finally:
        os.close(saved)


def fail(message: object, code: int = 2) -> None:
    """Print a one-line error and exit: code 2 for bad input, 1 for a failure while working
    (an I/O error, a full disk, out of memory)."""
    console.print(f"[red]error:[/red] {message}", highlight=False, soft_wrap=True)
    raise typer.Exit(code)


#: How loaded scenes answer rays (``warp-terrain --rays``; ``Scene.with_ray_backend``).
RAYS = {"backend": "auto"}


#: What the loader's cell option does (one text for every command that loads a scene).
LOAD_CELL_HELP = (
    "resample a DEM raster to square cells of this size [m] on load (a cell that divides the "
    "raster's extent; default: its own pixels), or the cell of a .npy/.npz heightmap"
)
#: The loader's cell option: ``--cell`` (and ``--dem-cell``) where a command has no other
#: ``--cell``; ``warp-terrain map``, whose ``--cell`` is the map's lattice, takes
#: :data:`DemCell` (``--dem-cell`` only).
LoadCell = Annotated[
    Optional[float],  # noqa: UP045 (typer needs Optional on 3.10)
    typer.Option("--cell", "--dem-cell", help=LOAD_CELL_HELP),
]
DemCell = Annotated[
    Optional[float],  # noqa: UP045
    typer.Option("--dem-cell", help=LOAD_CELL_HELP),
]


def load_or_exit(name_or_path: str, cell: float | None = None):
    """``Scene.load`` (with ``cell=`` when given: :data:`LoadCell`) with bad input (or an
    unreadable, truncated or corrupt file) reported as a one-line error and exit code 2;
    running out of memory while building it, exit code 1. The scene answers rays as
    ``--rays`` says."""
    from ..scene import Scene

    try:
        scene = Scene.load(name_or_path, **({} if cell is None else {"cell": cell}))
        return scene if RAYS["backend"] == "auto" else scene.with_ray_backend(RAYS["backend"])
    except (OSError, ValueError, TypeError) as e:
        fail(e)
    except MemoryError as e:
        fail(f"out of memory building scene {name_or_path!r}: {e}", code=1)
