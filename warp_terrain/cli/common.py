"""What every command shares: the console, Warp's quiet start, one-line errors, scene loading."""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import inspect
import math
from collections.abc import Callable, Iterable, Iterator, Mapping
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


def _check_known(who: str, names: Iterable[str], known: Iterable[str], what: str) -> None:
    """ValueError unless every one of ``names`` is in ``known`` (a decorator's arguments)."""
    unknown = set(names) - set(known)
    if unknown:
        raise ValueError(f"{who}: {sorted(unknown)} are not {what}")


def _flags(param: str, flags: Mapping[str, inspect.Parameter]) -> Callable[[Callable], Callable]:
    """Decorator: the command's parameter ``param`` replaced, where it stands, by the generated
    ``flags`` (typer reads the wrapper's signature, every parameter keyword-only); the command
    is called with their values as ``param``, a dict by the keys of ``flags``.

    Decorators made with it stack (:func:`option_flags` and :func:`vehicle_flags` on one
    command): the outer one reads the inner one's flags as the command's own parameters."""

    def decorate(command: Callable[..., Any]) -> Callable[..., Any]:
        own_hints = get_type_hints(command, include_extras=True)
        signature = inspect.signature(command).parameters
        if param not in signature:
            raise TypeError(f"{command.__name__} has no parameter {param!r} to take the flags")
        clash = {p.name for p in flags.values()} & set(signature)
        if clash:
            raise ValueError(f"{command.__name__}: flags {sorted(clash)} are its own parameters")
        params = []
        for p in signature.values():
            if p.name == param:
                params += flags.values()
            else:
                kind = own_hints.get(p.name, p.annotation)
                params.append(p.replace(annotation=kind, kind=inspect.Parameter.KEYWORD_ONLY))

        @functools.wraps(command)
        def wrapper(**kwargs: Any) -> Any:
            values = {key: kwargs.pop(p.name) for key, p in flags.items()}
            return command(**kwargs, **{param: values})

        wrapper.__signature__ = inspect.Signature(params)  # what typer reads
        wrapper.__annotations__ = {p.name: p.annotation for p in params}
        return wrapper

    return decorate


def _flag(name: str, default: Any, kind: Any, help_text: str) -> inspect.Parameter:
    """One generated ``--flag`` (typer's option), keyword-only; ``MISSING``: required."""
    return inspect.Parameter(
        name,
        inspect.Parameter.KEYWORD_ONLY,
        default=inspect.Parameter.empty if default is dataclasses.MISSING else default,
        annotation=Annotated[kind, typer.Option(help=help_text)],
    )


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
    (``cls(**options)`` inside its own checks: a bad value is the options' own message); the
    flags stand where that parameter does.

    Args:
        cls: the options dataclass.
        defaults: the command's own default of some fields (e.g. ``{"steps": 500}``).
        extra_help: text added to some fields' help (what the flag does in this command).
    """
    from ..options import option_help

    defaults, extra_help = dict(defaults or {}), dict(extra_help or {})
    hints = get_type_hints(cls)
    flags = {}
    for f in dataclasses.fields(cls):
        default = defaults.get(f.name, f.default)
        help_text = option_help(f) + (f"; {extra_help[f.name]}" if f.name in extra_help else "")
        kind = Optional[hints[f.name]] if default is None else hints[f.name]  # noqa: UP045
        flags[f.name] = _flag(f.name, default, kind, help_text)
    _check_known(
        "option_flags", set(defaults) | set(extra_help), flags, f"fields of {cls.__name__}"
    )
    return _flags("options", flags)


def vehicle_param(name: str) -> str:
    """The command parameter of vehicle field ``name``'s flag: the name without a unit suffix
    (``max_pitch_deg`` -> ``max_pitch``)."""
    from ..vehicle import FIELDS

    return name.removesuffix(f"_{FIELDS[name].unit}")


def vehicle_flag(name: str) -> str:
    """The ``--flag`` of vehicle field ``name`` (``max_pitch_deg`` -> ``--max-pitch``)."""
    return "--" + vehicle_param(name).replace("_", "-")


def vehicle_default(name: str, per_vehicle: bool = False) -> Any:
    """A vehicle field's flag default: a field that can be off, off (``None``), else the
    table's (the default tank's size); with ``per_vehicle`` a size as a list of one (one
    vehicle), every other field ``None`` (each vehicle: the table's default)."""
    from ..vehicle import FIELDS

    f = FIELDS[name]
    if per_vehicle:
        return [f.default] if f.required else None
    return None if f.off is not None else f.default


def vehicle_help(name: str, default: Any = None, count: str = "", extra: str = "") -> str:
    """A ``--flag``'s help for vehicle field ``name`` from the vehicle table
    (:data:`warp_terrain.vehicle.FIELDS`): its doc, unit and limits, "default off" (or the
    table's default) where the flag's ``default`` is ``None``, then ``count`` (how many
    values the flag takes) and ``extra``."""
    from ..vehicle import FIELDS

    f = FIELDS[name]
    limits = (
        "any number" if f.low == -math.inf else f"a number {'>' if f.strict else '>='} {f.low:g}"
    )
    parts = [f"{f.doc} [{f.unit}]", limits]
    if default is None:
        parts.append("default off" if f.off is not None else f"default {f.default:g}")
    return "; ".join(parts + [t for t in (count, extra) if t])


def vehicle_flags(
    names: Iterable[str],
    per_vehicle: bool = False,
    defaults: Mapping[str, Any] | None = None,
    extra_help: Mapping[str, str] | None = None,
) -> Callable[[Callable[..., Any]], Callable[..., Any]]:
    """Decorator: one ``--flag`` per vehicle field in ``names``, generated from the vehicle
    table (:data:`warp_terrain.vehicle.FIELDS`): its name (:func:`vehicle_flag`), a float
    (``Optional`` where the default is ``None``: off), default (:func:`vehicle_default`) and
    help (:func:`vehicle_help`).

    ``per_vehicle``: each flag a list, repeated once per vehicle type (the first size in
    ``names`` counts the vehicles, the other sizes give one per vehicle, the other fields one
    for all or one per vehicle: :func:`per_vehicle_fields`).

    The command takes the flags' values as one ``vehicle`` parameter, a dict by field name
    (``Vehicle(**vehicle)``, ``Routes.random(..., **vehicle)``; ``None``: the field's default,
    for a limit off); the flags stand where that parameter does. Stacks with
    :func:`option_flags`.

    Args:
        names: the vehicle fields, in the flags' order.
        per_vehicle: list flags, one value per vehicle type.
        defaults: the command's own default of some fields.
        extra_help: text added to some fields' help (what the flag does in this command).
    """
    from ..vehicle import FIELDS

    names = list(names)
    _check_known("vehicle_flags", names, FIELDS, "vehicle fields (warp_terrain.vehicle.FIELDS)")
    defaults, extra_help = dict(defaults or {}), dict(extra_help or {})
    _check_known("vehicle_flags", set(defaults) | set(extra_help), names, f"in {names}")
    sizes = [name for name in names if FIELDS[name].required]
    if per_vehicle and not sizes:
        raise ValueError(f"vehicle_flags: per_vehicle needs a size to count the vehicles: {names}")
    flags = {}
    for name in names:
        default = defaults.get(name, vehicle_default(name, per_vehicle))
        count = ""  # how many values a per-vehicle flag takes
        if per_vehicle and not FIELDS[name].required:
            count = "one, or one per vehicle"
        elif per_vehicle and name == sizes[0]:
            count = "repeat for several vehicle types"
        elif per_vehicle:
            count = f"one per {vehicle_flag(sizes[0])}"
        kind = list[float] if per_vehicle else float
        kind = Optional[kind] if default is None else kind  # noqa: UP045 (typer on 3.10)
        help_text = vehicle_help(name, default, count, extra_help.get(name, ""))
        flags[name] = _flag(vehicle_param(name), default, kind, help_text)
    return _flags("vehicle", flags)


def per_vehicle_fields(values: Mapping[str, list[float] | None]) -> list[dict[str, float | None]]:
    """The vehicles of :func:`vehicle_flags` ``(per_vehicle=True)``'s values: one dict of
    fields per vehicle (``None``: the field's default). The first size counts the vehicles;
    the other sizes must give one per vehicle, every other field none, one (for all) or one per
    vehicle; else a one-line error (:func:`fail`)."""
    from ..vehicle import FIELDS

    first, *others = [k for k in values if FIELDS[k].required]
    n = len(values[first])
    if any(len(values[k]) != n for k in others):
        fail(
            f"give {' and '.join(f'one {vehicle_flag(k)}' for k in others)} per "
            f"{vehicle_flag(first)}: got {n} {vehicle_flag(first)}, "
            + ", ".join(f"{len(values[k])} {vehicle_flag(k)}" for k in others)
        )
    columns = {}
    for k, v in values.items():
        if not v:
            columns[k] = [None] * n
        elif len(v) not in (1, n):
            fail(f"give one {vehicle_flag(k)}, or one per vehicle ({n}), got {len(v)}")
        else:
            columns[k] = list(v) * n if len(v) == 1 else list(v)
    return [{k: c[i] for k, c in columns.items()} for i in range(n)]
