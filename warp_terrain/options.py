"""Options of :func:`~warp_terrain.evaluate` and :func:`~warp_terrain.sweep`: one validated,
frozen object each, and the bounds every option is checked against.

* :class:`TableOptions` — the decision tables' options (``samples``, ``tol``, ``hull_check``,
  ``hull_grid``), shared by every vehicle of a launch; the host side of the kernels'
  ``TableOptions`` struct (:meth:`TableOptions.kernel_struct`).
* :class:`EvaluateOptions` — those plus how :class:`~warp_terrain.Evaluator` launches them
  (``sort``, ``bvh``, ``multipass``).
* :class:`SweepOptions` — the table options plus the sweep's (``steps``, ``dt``, ``seed``, ...).

``evaluate``, ``evaluate_device``, ``Evaluator``, ``sweep``, the Ray engine and the CLI take
these objects (``options=``); their keyword arguments (``samples=16, tol=...``) are the
convenient form and build the same object, so every check lives here, in ``__post_init__``.
A wrong type raises TypeError, a value out of range ValueError naming the value and the bound.

Warp's ``int`` is int32: an integer option larger than its bound here would wrap inside a kernel
(``samples=2**31`` became 0 obstruction samples), so every one is checked against the bounds
below before anything runs, and the message names the bound.

Every field is declared with :func:`option`: its help text, unit and limits (an integer's
bounds) are the one table that the checks here, the command line's flags (generated from the
fields by ``cli/common.py`` ``option_flags``) and their ``--help`` read.

Adding an option: an :func:`option` field (with its check) on the class it belongs to; if a
kernel reads it, the same field on the kernel struct (``kernels/ground.py`` ``TableOptions``),
which :meth:`TableOptions.kernel_struct` fills by name. Every command taking that class gets
its flag; the public functions' keyword shortcuts are held to the fields by
tests/test_options_table.py.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from typing import Any, TypeVar

import numpy as np

from .checks import shown
from .device_scene import BVH_CONSTRUCTORS
from .scene.model import SceneModel

#: K, obstruction samples per corner pair (4 K rays a special vehicle).
MAX_SAMPLES = 4096
#: Side of the SPEC §9 hull lattice (hull_grid² rays a vehicle).
MAX_HULL_GRID = 64
#: Steps of a sweep, and steps per launch: the kernel's step counter is int32 and
#: ``step + chunk_steps`` must not wrap.
MAX_STEPS = 2**30
#: Routes of a sweep (route ids are int32, 0 .. 2**31 - 1).
MAX_ROUTES = 2**31
#: Routes per launch or Ray task (a launch has at most 2**31 - 1 threads).
MAX_CHUNK_ROUTES = 2**31 - 1
#: Vehicles per evaluate launch (``chunk_size``): the corner pass runs 4 threads a vehicle.
MAX_CHUNK_VEHICLES = 2**29
#: Vehicles of a random fleet (``--random``), rays of ``bench``.
MAX_VEHICLES = 2**31 - 1
#: CPU worker threads (``workers``).
MAX_WORKERS = 1024
#: Ray task retries.
MAX_RETRIES = 1000
#: Default trajectory memory limit of a sweep [bytes] (``max_record_bytes``).
DEFAULT_MAX_RECORD_BYTES = 2 << 30
#: Default steps per sweep launch: the progress bar moves between launches.
DEFAULT_CHUNK_STEPS = 50


# -- checks of single values -------------------------------------------------------------------


def int_bounds(minimum: int, maximum: int | None) -> str:
    """An integer's bounds in words: ``"an integer in [1, 4,096]"`` or ``"an integer >= 0"``."""
    bound = f"in [{minimum:,}, {maximum:,}]" if maximum is not None else f">= {minimum:,}"
    return f"an integer {bound}"


def int_option(name: str, value: Any, minimum: int = 0, maximum: int | None = None) -> int:
    """``value`` as an int in [minimum, maximum]: TypeError if it is not an integer (a bool is
    not), ValueError naming the bound if it is outside."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an integer, got {shown(value)}")
    value = int(value)
    if value < minimum or (maximum is not None and value > maximum):
        raise ValueError(f"{name} must be {int_bounds(minimum, maximum)}, got {value:,}")
    return value


def bool_option(name: str, value: Any, none_ok: bool = False) -> bool | None:
    """``value`` as a bool (``None`` passes when ``none_ok``); TypeError for anything else."""
    if value is None and none_ok:
        return None
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(
            f"{name} must be True or False{' or None' if none_ok else ''}, got {shown(value)}"
        )
    return bool(value)


def _is_number(value: Any) -> bool:
    return not isinstance(value, (bool, np.bool_)) and isinstance(
        value, (int, float, np.integer, np.floating)
    )


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity, where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def check_workers(workers: Any) -> int:
    """CPU threads: ``workers`` within the bounds of :attr:`SweepOptions.workers` ([1,
    ``MAX_WORKERS``]), or every core this process may use (:func:`available_cores`) for
    ``None``."""
    if workers is None:
        return available_cores()
    meta = option_field(SweepOptions, "workers").metadata
    return int_option("workers", workers, meta["minimum"], meta["maximum"])


def check_chunk_size(chunk_size: Any) -> int | None:
    """``chunk_size`` (vehicles per evaluate launch) in [1, ``MAX_CHUNK_VEHICLES``], or None."""
    if chunk_size is None:
        return None
    return int_option("chunk_size", chunk_size, 1, MAX_CHUNK_VEHICLES)


def seed_value(seed: Any) -> int:
    """A sweep seed (any int, not a bool) taken mod 2**32."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be an integer, got {shown(seed)}")
    return int(seed) % 2**32


def seed_i32(seed: Any) -> int:
    """``seed mod 2**32`` as the int32 with the same bits (Warp's ``int``)."""
    s = seed_value(seed)
    return s - 2**32 if s >= 2**31 else s


def check_scene(scene: Any):
    """``scene`` if it is a :class:`~warp_terrain.Scene`; a TypeError that says how to load
    one otherwise (a name or path is not loaded here: that would rebuild the scene and its BVH
    every call)."""
    if isinstance(scene, SceneModel):
        return scene
    hint = ""
    if isinstance(scene, (str, os.PathLike)):
        hint = f"; load it once with wt.Scene.load({str(scene)!r}) and pass the Scene"
    raise TypeError(f"scene must be a warp_terrain.Scene, got {type(scene).__name__}{hint}")


# -- the options table: every field's help, unit and limits ---------------------------------


def option(
    default: Any = dataclasses.MISSING,
    *,
    help: str,
    unit: str | None = None,
    minimum: int | None = None,
    maximum: int | None = None,
    limits: str | Callable[[], str] | None = None,
) -> Any:
    """A field of an options dataclass and its row of the options table (field metadata).

    Args:
        default: the default (none: the option is required).
        help: what the option is, in words (the CLI's help text, without unit or limits).
        unit: its unit (``"m"``, ``"s"``, ``"bytes"``), or None.
        minimum, maximum: an integer option's bounds, checked by :func:`int_field` (maximum
            None: no upper bound).
        limits: the accepted values in words (or a callable returning them) where they are not
            an integer's bounds; for an integer, overrides the words of its bounds.
    """
    meta = {"help": help, "unit": unit, "minimum": minimum, "maximum": maximum, "limits": limits}
    return dataclasses.field(default=default, metadata=meta)


def option_limits(f: dataclasses.Field) -> str | None:
    """A field's accepted values in words (:func:`option`'s ``limits``, or its integer bounds)."""
    limits = f.metadata.get("limits")
    if callable(limits):
        return limits()
    if limits is None and f.metadata.get("minimum") is not None:
        return int_bounds(f.metadata["minimum"], f.metadata["maximum"])
    return limits


def option_help(f: dataclasses.Field) -> str:
    """A field's help text with its unit and limits, e.g. ``"height tolerance of every
    comparison (SPEC §2) [m]; a finite number >= 0"`` (the CLI flag's help)."""
    unit, limits = f.metadata.get("unit"), option_limits(f)
    return f.metadata["help"] + (f" [{unit}]" if unit else "") + (f"; {limits}" if limits else "")


def option_field(cls: type, name: str) -> dataclasses.Field:
    """The field ``name`` of options dataclass ``cls``."""
    return next(f for f in fields(cls) if f.name == name)


def int_field(obj: Any, name: str) -> int | None:
    """Field ``name`` of ``obj`` checked against the bounds of its :func:`option` (None passes
    where that is the default), and set to the plain int."""
    f = option_field(type(obj), name)
    value = getattr(obj, name)
    if value is None and f.default is None:
        return None
    value = int_option(name, value, f.metadata["minimum"], f.metadata["maximum"])
    _set(obj, name, value)
    return value


# -- option objects ----------------------------------------------------------------------------


def _set(obj: Any, name: str, value: Any) -> None:
    object.__setattr__(obj, name, value)  # normalise a field of a frozen dataclass


def _bvh_limits() -> str:
    from .device_scene import BVH_CONSTRUCTORS

    return f"one of {', '.join(BVH_CONSTRUCTORS)} (default: the device's)"


@dataclass(frozen=True, kw_only=True)
class TableOptions:
    """The decision tables' options (SPEC §2, §3, §9), shared by every vehicle of a launch.

    Attributes:
        samples: K obstruction samples per corner pair (SPEC §3), int in [1, 4096].
        tol: height tolerance [m] of every comparison (SPEC §2), a finite number >= 0 (not a
            bool; NumPy scalars are).
        hull_check: the SPEC §9 hull-strike check.
        hull_grid: side of its lattice (hull_grid² rays a vehicle), int in [1, 64]; read only
            with ``hull_check``.
    """

    samples: int = option(
        16, help="obstruction samples K per corner pair (SPEC §3)", minimum=1, maximum=MAX_SAMPLES
    )
    tol: float = option(
        1e-4,
        help="height tolerance of every comparison (SPEC §2)",
        unit="m",
        limits="a finite number >= 0",
    )
    hull_check: bool = option(False, help="the SPEC §9 hull-strike check")
    hull_grid: int = option(
        4,
        help="side of the hull-check lattice (hull_grid² rays a vehicle; read only with the "
        "hull check)",
        minimum=1,
        maximum=MAX_HULL_GRID,
    )

    def __post_init__(self) -> None:
        int_field(self, "samples")
        if not _is_number(self.tol):
            raise TypeError(f"tol must be a number of metres, got {shown(self.tol)}")
        if not (math.isfinite(self.tol) and self.tol >= 0):
            raise ValueError(f"tol must be a finite number >= 0 m, got {shown(self.tol)}")
        _set(self, "tol", float(self.tol))
        _set(self, "hull_check", bool_option("hull_check", self.hull_check))
        int_field(self, "hull_grid")

    @property
    def kernel_hull_grid(self) -> int:
        """The kernels' ``hull_grid``: the lattice side, 0 with the hull check off."""
        return self.hull_grid if self.hull_check else 0

    @property
    def first_object(self) -> bool:
        """Does the collision test name the first colliding object in scene order (SPEC §12's
        ``object``)? Evaluations and maps report it; a sweep (:class:`SweepOptions`) counts
        only the status, so its scan ends at any hit (the same statuses)."""
        return True

    def table_dict(self, as_kernels: bool = False) -> dict[str, Any]:
        """The table options by name, in field order (provenance, checkpoint parameters);
        ``as_kernels``: ``hull_grid`` as the kernels read it (0 with the hull check off)."""
        values = {f.name: getattr(self, f.name) for f in fields(TableOptions)}
        if as_kernels:
            values["hull_grid"] = self.kernel_hull_grid
        return values

    def table_key(self) -> tuple:
        """The table options as the kernels see them (equal keys: equal results)."""
        return tuple(self.table_dict(as_kernels=True).values())

    def kernel_struct(self):
        """The kernels' ``TableOptions`` struct (``kernels/ground.py``): each of its fields
        from the field of the same name here (``hull_grid``: :attr:`kernel_hull_grid`;
        ``first_object``: the property of that name)."""
        from .kernels.ground import TableOptions as KernelTableOptions

        struct = KernelTableOptions()
        for name in KernelTableOptions.vars:
            value = self.kernel_hull_grid if name == "hull_grid" else getattr(self, name)
            setattr(struct, name, int(value) if isinstance(value, bool) else value)
        return struct


@dataclass(frozen=True, kw_only=True)
class EvaluateOptions(TableOptions):
    """Options of :func:`~warp_terrain.evaluate`, :func:`~warp_terrain.evaluate_device` and
    :class:`~warp_terrain.Evaluator`: the table options (:class:`TableOptions`) and

    Attributes:
        sort: process vehicles in Morton order of their centres (``None``: where it pays,
            ``ordering.sort_pays``: large BVH batches, never a heightfield).
            Results are in input order either way.
        bvh: terrain BVH constructor, one of ``device_scene.BVH_CONSTRUCTORS`` (``None``: the
            device's default).
        multipass: the multi-pass launch (``None``: on CUDA); see :class:`~warp_terrain.Evaluator`.
            Results never depend on it (on CUDA: up to float rounding, ~1e-5 m).
    """

    sort: bool | None = option(
        None,
        help="process vehicles in Morton order of their centres (default: where it pays); "
        "results are in input order either way",
    )
    bvh: str | None = option(None, help="terrain BVH constructor", limits=_bvh_limits)
    multipass: bool | None = option(
        None, help="the multi-pass launch (default: on CUDA); results never depend on it"
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        _set(self, "sort", bool_option("sort", self.sort, none_ok=True))
        _set(self, "multipass", bool_option("multipass", self.multipass, none_ok=True))
        if self.bvh is not None:
            if self.bvh not in BVH_CONSTRUCTORS:
                raise ValueError(f"bvh must be one of {BVH_CONSTRUCTORS}, got {shown(self.bvh)}")

    def key(self) -> tuple:
        """What an :class:`~warp_terrain.Evaluator` is made of (its cache key, with the device)."""
        return (*self.table_key(), self.sort, self.bvh, self.multipass)


@dataclass(frozen=True, kw_only=True)
class SweepOptions(TableOptions):
    """Options of :func:`~warp_terrain.sweep` and the Ray engine: the table options
    (:class:`TableOptions`) and

    Attributes:
        steps: steps per route, int in [0, 2**30] (the kernel's step counter is int32).
        dt: step duration [s], a finite number > 0.
        seed: the sweep's seed (any int; taken mod 2**32, :attr:`kernel_seed`).
        record_every: record the pose every this many steps, in [0, steps] (0: no trajectory).
        workers: CPU threads (``None``: every core), in [1, 1024]. Never changes a result.
        chunk_steps: steps per launch, in [1, 2**30] (the progress bar moves between them).
        chunk_routes: routes per launch or Ray task, in [1, 2**31 - 1] (``None``: by device).
        max_record_bytes: trajectory memory limit [bytes], >= 0 (:meth:`check_record_memory`).
        interact: routes among routes (SPEC §12): every route's vehicle is an object to every
            other; one device and the local engine only (:meth:`check_unsharded`).
        sort: step the routes in the Morton order of their centres, re-sorted before each
            chunk of steps (``None``: where it pays, ``ordering.routes_sort_pays``: on CUDA).
            Results never depend on it. The interacting engine keeps its routes in the Morton
            order of their starts whatever it says.
    """

    steps: int = option(help="steps per route", minimum=0, maximum=MAX_STEPS)
    dt: float = option(help="step duration", unit="s", limits="a finite number > 0")
    seed: int = option(0, help="the sweep's seed", limits="any integer, taken mod 2**32")
    record_every: int = option(
        0,
        help="record the pose every this many steps (0: no trajectory)",
        minimum=0,
        maximum=MAX_STEPS,
        limits="an integer in [0, steps]",
    )
    workers: int | None = option(
        None,
        help="CPU threads (default: every core); never changes a result",
        minimum=1,
        maximum=MAX_WORKERS,
    )
    chunk_steps: int = option(
        DEFAULT_CHUNK_STEPS,
        help="steps per launch (the progress bar moves between launches)",
        minimum=1,
        maximum=MAX_STEPS,
    )
    chunk_routes: int | None = option(
        None,
        help="routes per launch or Ray task (default: by device)",
        minimum=1,
        maximum=MAX_CHUNK_ROUTES,
    )
    max_record_bytes: int = option(
        DEFAULT_MAX_RECORD_BYTES, help="trajectory memory limit", unit="bytes", minimum=0
    )
    interact: bool = option(
        False,
        help="routes see each other: every route's vehicle is an object to every other "
        "(SPEC §12; one device, never sharded)",
    )
    sort: bool | None = option(
        None,
        help="step the routes in the Morton order of their centres, re-sorted every chunk of "
        "steps (default: where it pays, on CUDA); results never depend on it",
    )

    @property
    def first_object(self) -> bool:
        """A sweep reports no ``object``: any colliding object blocks a step alike."""
        return False

    def __post_init__(self) -> None:
        steps = int_field(self, "steps")
        if not _is_number(self.dt):
            raise TypeError(f"dt must be a number of seconds, got {shown(self.dt)}")
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be a finite number > 0 s, got {shown(self.dt)}")
        _set(self, "dt", float(self.dt))
        seed_value(self.seed)
        _set(self, "seed", int(self.seed))
        record_every = int_field(self, "record_every")
        if record_every > steps:
            raise ValueError(
                f"record_every={record_every} is more than steps={steps}: nothing to record"
            )
        int_field(self, "workers")
        int_field(self, "chunk_routes")
        super().__post_init__()
        int_field(self, "chunk_steps")
        int_field(self, "max_record_bytes")
        _set(self, "interact", bool_option("interact", self.interact))
        _set(self, "sort", bool_option("sort", self.sort, none_ok=True))

    @property
    def n_records(self) -> int:
        """Trajectory points a route records (``steps // record_every``; 0 without)."""
        return self.steps // self.record_every if self.record_every else 0

    @property
    def kernel_seed(self) -> int:
        """The seed as the kernels' int32 (:func:`seed_i32`)."""
        return seed_i32(self.seed)

    def check_record_memory(self, n: int) -> None:
        """ValueError when recording ``n`` routes' trajectories needs more than
        ``max_record_bytes`` (checked before anything runs)."""
        from .kernels.sweep import RECORD_BYTES

        n_rec = self.n_records
        need = n * n_rec * RECORD_BYTES
        if self.record_every and need > self.max_record_bytes:
            raise ValueError(
                f"record_every={self.record_every} records {n_rec} points for each of {n} "
                f"routes: {need:,} bytes ({need / 2**30:.2f} GiB) needed, more than "
                f"max_record_bytes={self.max_record_bytes:,}; record less often (larger "
                "record_every), sweep fewer routes, or raise max_record_bytes"
            )

    def check_unsharded(self, where: str) -> None:
        """ValueError when ``interact`` is on for an engine that shards routes (``where``:
        "on the Ray engine", "on 2 devices"): interacting routes depend on each other."""
        if self.interact:
            raise ValueError(
                f"interact=True cannot run {where}: interacting routes depend on each other "
                "and cannot be sharded; sweep them on one device with engine='local'"
            )

    def as_dict(self) -> dict[str, Any]:
        """The options as keyword arguments of :func:`~warp_terrain.sweep`."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def replace(self, **changes: Any) -> SweepOptions:
        """A copy with ``changes`` (checked again)."""
        return dataclasses.replace(self, **changes)


Options = TypeVar("Options", bound=TableOptions)


def resolve_options(
    cls: type[Options], options: Options | None, keywords: Mapping[str, Any]
) -> Options:
    """The one options object of a call: ``options`` when given (then every keyword option
    must be left at its default: TypeError naming those that are not), else ``cls(**keywords)``.

    ``keywords`` are the call's option keywords (``samples=..., tol=...``), by field name.
    """
    if options is None:
        return cls(**keywords)
    if not isinstance(options, cls):
        raise TypeError(
            f"options must be a warp_terrain.options.{cls.__name__}, got {type(options).__name__}"
        )
    defaults = {f.name: f.default for f in fields(cls)}
    changed = [k for k, v in keywords.items() if k in defaults and not _same(v, defaults[k])]
    if changed:
        raise TypeError(
            f"give the options either as options= or as keywords, not both: {changed} "
            "also given (set them on the options object)"
        )
    return options


def sweep_options(options: SweepOptions | None, **keywords: Any) -> SweepOptions:
    """The one :class:`~warp_terrain.options.SweepOptions` of a call: ``options``, or the
    keyword options (``steps`` and ``dt`` needed then)."""
    if options is None and (keywords["steps"] is None or keywords["dt"] is None):
        missing = [k for k in ("steps", "dt") if keywords[k] is None]
        raise TypeError(f"sweep needs {' and '.join(missing)} (or options=SweepOptions(...))")
    return resolve_options(SweepOptions, options, keywords)


def _same(value: Any, default: Any) -> bool:
    if default is dataclasses.MISSING:
        return value is None
    return value is default or (type(value) is type(default) and value == default)
