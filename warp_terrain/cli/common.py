"""What every command shares: the console, Warp's quiet start, one-line errors, scene loading."""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import inspect
from collections.abc import Callable, Iterator, Mapping
from typing import Annotated, Any, Optional, get_type_hints

import typer
from rich.console import Console
from rich.text import Text

#: The one console every command prints with. ``markup=False``: messages, table cells and
#: titles are printed as they are, so units such as "[ms]" and "[deg]" and file names with
#: brackets survive (rich would read them as markup tags and drop them).
console = Console(markup=False)

#: The command line's exit codes: README.md's table (tests/test_cli_exit_codes.py holds the
#: two to each other). Usage errors typer finds (an unknown option, a missing argument) are
#: bad input too.
EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT = 0, 1, 2
EXIT_CODES = {
    EXIT_OK: "success",
    EXIT_FAILURE: "a failure while working: an I/O error writing results (full disk, a file "
    "gone), out of memory (host or device)",
    EXIT_BAD_INPUT: "bad input: an option or argument (typer's usage errors too), a scene, "
    "fleet, mesh or DEM file (missing, unreadable, bad content), an output path that is not "
    "writable (checked before any work)",
}


def quiet_warp(verbose: bool = False) -> None:
    """Initialise Warp (:func:`warp_terrain.warp_init.init`); unless ``verbose`` (or
    ``WARP_TERRAIN_VERBOSE=1``), without its banner, module-load lines or the CUDA driver
    warning of machines without a GPU."""
    from .. import warp_init

    warp_init.init(verbose or None)


def fail(message: object, code: int = EXIT_BAD_INPUT) -> None:
    """Print a one-line error and exit with ``code`` (:data:`EXIT_CODES`): bad input by
    default, :data:`EXIT_FAILURE` for a failure while working (an I/O error, a full disk, out
    of memory)."""
    console.print(Text("error:", style="red"), str(message), highlight=False, soft_wrap=True)
    raise typer.Exit(code)


def warn(message: object) -> None:
    """Print a one-line warning (the command goes on)."""
    console.print(Text("warning:", style="yellow"), str(message), highlight=False, soft_wrap=True)


def is_out_of_memory(e: BaseException) -> bool:
    """A MemoryError, or Warp's allocation failure (a RuntimeError "Failed to allocate N bytes
    on device 'D'", from the host or a GPU)."""
    return isinstance(e, MemoryError) or (
        isinstance(e, RuntimeError) and str(e).startswith("Failed to allocate")
    )


@contextlib.contextmanager
def out_of_memory_fails(hint: str) -> Iterator[None]:
    """Running out of memory inside (host or device, NumPy or Warp) is one ``error:`` line
    ending in ``hint`` (what to make smaller) and :data:`EXIT_FAILURE`; other errors pass."""
    try:
        yield
    except (MemoryError, RuntimeError) as e:
        if not is_out_of_memory(e):
            raise
        fail(f"out of memory: {e or type(e).__name__}; {hint}", code=EXIT_FAILURE)


#: How loaded scenes answer rays (``warp-terrain --rays``; ``Scene.with_ray_backend``).
RAYS = {"backend": "auto"}
#: The up axis of mesh files (``warp-terrain --up``; ``Scene.load(mesh, up=...)``): None = not
#: given ("y", refusing a mesh that looks Z-up).
MESH = {"up": None}


def load_options(name_or_path: str) -> dict:
    """The ``Scene.load`` keywords the global options give for ``name_or_path``; ``--up`` for
    anything but a mesh file is bad input."""
    from pathlib import Path

    from ..scene.io import mesh_suffixes

    if MESH["up"] is None:
        return {}
    if Path(name_or_path).suffix.lower() not in mesh_suffixes():
        fail(
            f"--up is for mesh files ({' '.join(mesh_suffixes())}), not {name_or_path!r} "
            '(a scene file sets up = "z" in its [terrain] table)'
        )
    return {"up": MESH["up"]}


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
        options = load_options(name_or_path) | ({} if cell is None else {"cell": cell})
        with out_of_memory_fails(f"building scene {name_or_path!r}: use a coarser cell"):
            scene = Scene.load(name_or_path, **options)
        return scene if RAYS["backend"] == "auto" else scene.with_ray_backend(RAYS["backend"])
    except (OSError, ValueError, TypeError) as e:
        fail(e)


def vehicle_help(name: str, extra: str = "") -> str:
    """A ``--flag``'s help for vehicle field ``name`` from the vehicle table
    (:data:`warp_terrain.vehicle.FIELDS`): its doc and unit, then ``extra``."""
    from ..vehicle import FIELDS

    f = FIELDS[name]
    return f"{f.doc} [{f.unit}]{extra}"


def option_flags(
    cls: type,
    defaults: Mapping[str, Any] | None = None,
    extra_help: Mapping[str, str] | None = None,
) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorator: one ``--flag`` per field of the options dataclass ``cls``
    (:class:`~warp_terrain.options.TableOptions` and its subclasses), generated from the field:
    its name (``hull_grid`` -> ``--hull-grid``, a bool ``--hull-check/--no-hull-check``), type,
    default and help with unit and limits (:func:`warp_terrain.options.option_help`).

    The command takes the flags' values as one ``options`` parameter, a dict by field name
    (``cls(**options)`` inside its own checks: a bad value is the options' own message).

    Args:
        cls: the options dataclass.
        defaults: the command's own default of some fields (e.g. ``{"steps": 500}``).
        extra_help: text added to some fields' help (what the flag does in this command).
    """
    from ..options import option_help

    defaults, extra_help = dict(defaults or {}), dict(extra_help or {})
    hints = get_type_hints(cls)
    flags = []
    for f in dataclasses.fields(cls):
        default = defaults.get(f.name, f.default)
        help_text = option_help(f) + (f"; {extra_help[f.name]}" if f.name in extra_help else "")
        kind = Optional[hints[f.name]] if default is None else hints[f.name]  # noqa: UP045
        flags.append(
            inspect.Parameter(
                f.name,
                inspect.Parameter.KEYWORD_ONLY,
                default=inspect.Parameter.empty if default is dataclasses.MISSING else default,
                annotation=Annotated[kind, typer.Option(help=help_text)],
            )
        )
    unknown = (set(defaults) | set(extra_help)) - {p.name for p in flags}
    if unknown:
        raise ValueError(f"option_flags: {sorted(unknown)} are not fields of {cls.__name__}")

    def decorate(command: Callable[..., Any]) -> Callable[..., Any]:
        own_hints = get_type_hints(command, include_extras=True)
        own = [
            p.replace(annotation=own_hints.get(p.name, p.annotation))
            for p in inspect.signature(command).parameters.values()
            if p.name != "options"
        ]

        @functools.wraps(command)
        def wrapper(**kwargs: Any) -> Any:
            values = {p.name: kwargs.pop(p.name) for p in flags}
            return command(**kwargs, options=values)

        params = own + flags
        wrapper.__signature__ = inspect.Signature(params)  # what typer reads
        wrapper.__annotations__ = {p.name: p.annotation for p in params}
        return wrapper

    return decorate
