"""Monte-Carlo route sweeps (SPEC §10): many seeded routes stepped across the terrain at once.

``sweep(scene, routes, steps=..., dt=...) -> SweepResult``. One Warp thread per route loops over
a chunk of steps inside the kernel (``kernels/sweep.py``; the step rule is documented there);
the host launches chunk after chunk (a CUDA graph replayed on GPUs) and updates a progress bar
between them. Randomness comes from (seed, route id, step) alone, so a route's result is the
same bit for bit alone or in a batch, in any route or step chunking, with any number of CPU
threads, and on any machine with the same device kind.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from queue import Empty, SimpleQueue
from typing import Any

import numpy as np
import warp as wp

from .checks import (
    BYTES_PER_ROUTE,
    MAX_CHUNK_ROUTES,
    MAX_ROUTES,
    MAX_STEPS,
    check_memory,
    int_option,
)
from .device_scene import device_scene, resolve_device
from .enums import Status
from .evaluate import _cpu_workers, check_scene, check_table_options, table_options
from .fleet import check_field, numeric_field
from .kernels.sweep import (
    TRAJ_VALUES,
    RouteParams,
    RouteState,
    advance_kernel,
    init_kernel,
    sweep_kernel,
)
from .progress import progress_reporter as _progress
from .scene import Scene
from .shards import shard_bounds, worker_pool

#: Float fields of :class:`Routes`, each (R,) or (1,) float32.
ROUTE_FIELDS = (
    "cx",
    "cz",
    "heading_deg",
    "speed",
    "length",
    "width",
    "clearance",
    "max_pitch_deg",
    "max_roll_deg",
    "heading_noise_deg",
    "block_turn_deg",
    "waypoint_radius",
)

#: Default routes per launch (bounds device memory: about 120 bytes a route + trajectory).
DEFAULT_CHUNK_ROUTES = {"cpu": 1 << 18, "cuda": 1 << 22}
#: Default steps per launch: the progress bar moves between launches.
DEFAULT_CHUNK_STEPS = 50

#: Route shards per CPU worker thread, taken as threads come free (load balance); 1 = one
#: shard a thread (what benchmarks/cpu_scaling.py compares against).
SHARDS_PER_WORKER = 4
#: Fewest route-steps worth a shard (a shard costs about 1 ms of copies and launches).
MIN_SHARD_ROUTE_STEPS = 50_000

#: Trajectory memory limit [bytes] unless ``max_record_bytes`` says otherwise.
DEFAULT_MAX_RECORD_BYTES = 2 << 30
#: Bytes per recorded trajectory point: cx, cz, y, pitch, roll float32 + blocked uint8.
RECORD_BYTES = 4 * TRAJ_VALUES + 1
MAX_ROUTE_ID = 2**31 - 1


@dataclass(frozen=True)
class Routes:
    """R routes as a struct of arrays; a field of length 1 is shared by all routes.

    Attributes:
        cx, cz: start centre [m], world coordinates, float64.
        heading_deg: start heading ψ [deg], from +X toward +Z.
        speed: v [m/s], >= 0; each step moves v·dt.
        length, width: hull sizes [m], > 0. clearance: belly height [m], >= 0.
        max_pitch_deg, max_roll_deg: SPEC §9 limits [deg]; inf = off.
        heading_noise_deg: std of the seeded heading change of every step [deg], >= 0.
        block_turn_deg: after a blocked step turn by U(-b, b) [deg], 0 <= b <= 180; 0 = no turn.
        waypoint_radius: a waypoint counts as passed within this distance [m], > 0.
        waypoints: (R or 1, W, 2) float64 waypoint (x, z) [m], world, or ``None``.
        waypoint_count: (R,) or (1,) int32 waypoints used per route (<= W; 0 = none).
        route_id: (R,) int64 ids seeding each route's random stream (default 0..R-1). Slices
            (``routes[a:b]``) keep them, so a slice run elsewhere gives the same results.
    """

    cx: np.ndarray
    cz: np.ndarray
    heading_deg: np.ndarray
    speed: np.ndarray
    length: np.ndarray
    width: np.ndarray
    clearance: np.ndarray
    max_pitch_deg: np.ndarray
    max_roll_deg: np.ndarray
    heading_noise_deg: np.ndarray
    block_turn_deg: np.ndarray
    waypoint_radius: np.ndarray
    waypoints: np.ndarray | None
    waypoint_count: np.ndarray
    route_id: np.ndarray

    def __init__(
        self,
        cx: Any,
        cz: Any,
        heading_deg: Any = 0.0,
        speed: Any = 5.0,
        length: Any = 7.0,
        width: Any = 3.5,
        clearance: Any = 0.45,
        *,
        max_pitch_deg: Any = math.inf,
        max_roll_deg: Any = math.inf,
        heading_noise_deg: Any = 0.0,
        block_turn_deg: Any = 0.0,
        waypoints: Any = None,
        waypoint_count: Any = None,
        waypoint_radius: Any = 5.0,
        route_id: Any = None,
    ) -> None:
        values = dict(
            cx=cx,
            cz=cz,
            heading_deg=heading_deg,
            speed=speed,
            length=length,
            width=width,
            clearance=clearance,
            max_pitch_deg=math.inf if max_pitch_deg is None else max_pitch_deg,
            max_roll_deg=math.inf if max_roll_deg is None else max_roll_deg,
            heading_noise_deg=heading_noise_deg,
            block_turn_deg=block_turn_deg,
            waypoint_radius=waypoint_radius,
        )
        arrays = {k: _float_field(k, v) for k, v in values.items()}
        sizes = {k: len(a) for k, a in arrays.items() if len(a) != 1}
        wps = None
        if waypoints is not None:
            wps = np.asarray(waypoints)
            if wps.ndim == 2 and wps.shape[1] == 2:
                wps = wps[None]
            if wps.ndim != 3 or wps.shape[2] != 2 or wps.shape[1] == 0:
                raise ValueError(
                    f"waypoints must have shape (R, W, 2) or (W, 2) with W >= 1, got {wps.shape}"
                )
            if not np.issubdtype(wps.dtype, np.number):
                raise TypeError(f"waypoints must be numeric, got dtype {wps.dtype}")
            wps = np.ascontiguousarray(wps, np.float64)  # world coordinates (#15)
            if not np.isfinite(wps).all():
                raise ValueError("waypoints contain NaN or inf")
            if len(wps) != 1:
                sizes["waypoints"] = len(wps)
        n_wp = 0 if wps is None else wps.shape[1]
        if waypoint_count is None:
            count = np.array([n_wp], np.int32)
        else:
            count = _int_field("waypoint_count", waypoint_count)
            if wps is None and np.any(count != 0):
                raise ValueError("waypoint_count > 0 needs waypoints")
            _check(
                "waypoint_count", count, (count >= 0) & (count <= n_wp), f"must be in [0, {n_wp}]"
            )
            count = count.astype(np.int32)
            if len(count) != 1:
                sizes["waypoint_count"] = len(count)
        if route_id is not None:
            rid = _int_field("route_id", route_id)
            _check(
                "route_id",
                rid,
                (rid >= 0) & (rid <= MAX_ROUTE_ID),
                f"must be in [0, {MAX_ROUTE_ID}]",
            )
            sizes["route_id"] = len(rid)
        if len(set(sizes.values())) > 1:
            raise ValueError(
                "route fields have mismatched lengths "
                + ", ".join(f"{k}={n}" for k, n in sizes.items())
                + " (each must have the number of routes or length 1)"
            )
        n = max(sizes.values(), default=1)
        if route_id is None:
            if n > MAX_ROUTE_ID + 1:
                raise ValueError(f"at most {MAX_ROUTE_ID + 1} routes, got {n}")
            rid = np.arange(n, dtype=np.int64)
        for name in ("speed", "clearance", "heading_noise_deg"):
            _check(name, arrays[name], arrays[name] >= 0, "must be >= 0")
        for name in ("length", "width", "waypoint_radius"):
            _check(name, arrays[name], arrays[name] > 0, "must be > 0 m")
        for name in ("max_pitch_deg", "max_roll_deg"):
            _check(name, arrays[name], arrays[name] > 0, "must be > 0 deg (inf = off)")
        b = arrays["block_turn_deg"]
        _check("block_turn_deg", b, (b >= 0) & (b <= 180), "must be in [0, 180] deg")
        for k, a in arrays.items():
            object.__setattr__(self, k, a)
        object.__setattr__(self, "waypoints", wps)
        object.__setattr__(self, "waypoint_count", count)
        object.__setattr__(self, "route_id", rid.astype(np.int64))

    def __len__(self) -> int:
        return len(self.route_id)

    def __getitem__(self, index: Any) -> Routes:
        """The routes selected by a slice, an index array or a mask; ids are kept."""
        n = len(self)
        sel = np.arange(n)[index]
        sel = np.atleast_1d(sel)

        def pick(a: np.ndarray | None) -> np.ndarray | None:
            if a is None or len(a) == 1:
                return a
            return a[sel]

        return Routes(
            **{k: pick(getattr(self, k)) for k in ROUTE_FIELDS},
            waypoints=pick(self.waypoints),
            waypoint_count=pick(self.waypoint_count),
            route_id=self.route_id[sel],
        )

    @classmethod
    def random(
        cls,
        scene: Scene,
        n: int,
        seed: int = 0,
        *,
        margin: float = 20.0,
        speed: float = 5.0,
        length: float = 7.0,
        width: float = 3.5,
        clearance: float = 0.45,
        heading_noise_deg: float = 2.0,
        block_turn_deg: float = 45.0,
        max_pitch_deg: float = math.inf,
        max_roll_deg: float = math.inf,
    ) -> Routes:
        """``n`` routes with starts uniform in the scene bounds shrunk by ``margin`` [m] and
        headings uniform in [0, 360), drawn with ``numpy.random.default_rng(seed)``."""
        n = int_option("n", n, 1, MAX_ROUTES)
        check_memory(f"{n:,} routes", n * BYTES_PER_ROUTE, "sweep fewer routes")
        if not (isinstance(margin, (int, float)) and math.isfinite(margin) and margin >= 0):
            raise ValueError(f"margin must be a finite number >= 0 m, got {margin!r}")
        (x0, z0), (x1, z1) = scene.bounds
        if x1 - x0 <= 2 * margin or z1 - z0 <= 2 * margin:
            raise ValueError(
                f"margin={margin} m leaves no room in the scene bounds "
                f"x [{x0:g}, {x1:g}] z [{z0:g}, {z1:g}] m"
            )
        rng = np.random.default_rng(_seed_value(seed))
        return cls(
            cx=rng.uniform(x0 + margin, x1 - margin, n),
            cz=rng.uniform(z0 + margin, z1 - margin, n),
            heading_deg=rng.uniform(0.0, 360.0, n),
            speed=speed,
            length=length,
            width=width,
            clearance=clearance,
            max_pitch_deg=max_pitch_deg,
            max_roll_deg=max_roll_deg,
            heading_noise_deg=heading_noise_deg,
            block_turn_deg=block_turn_deg,
        )

    def field(self, name: str) -> np.ndarray:
        """Field ``name`` broadcast to (R,)."""
        return np.broadcast_to(getattr(self, name), (len(self),))


@dataclass
class Trajectory:
    """Poses recorded after steps ``record_every, 2·record_every, ...`` (T points a route).

    Attributes:
        record_every: steps between points. step: (T,) int step count at each point.
        cx, cz: (R, T) float64 centre [m], world. y: (R, T) float32 its height [m] (NaN
            before any legal pose).
        pitch, roll: (R, T) float32 [rad].
        blocked: (R, T) bool, the step just recorded was blocked.
    """

    record_every: int
    step: np.ndarray
    cx: np.ndarray
    cz: np.ndarray
    y: np.ndarray
    pitch: np.ndarray
    roll: np.ndarray
    blocked: np.ndarray


#: Per-step trajectory fields of :class:`Trajectory`.
TRAJ_FIELDS = ("cx", "cz", "y", "pitch", "roll", "blocked")

#: Per-route columns of :class:`SweepResult`, in table order, with their units (``None``: an
#: id, a count, a code or a flag); Parquet files carry them as Arrow field metadata ``unit``.
RESULT_COLUMNS: dict[str, str | None] = {
    "route_id": None,
    "start_cx": "m",
    "start_cz": "m",
    "start_heading_deg": "deg",
    "distance": "m",
    "blocked_steps": None,
    "blocked_belly_strike": None,
    "blocked_too_steep": None,
    "blocked_no_ground": None,
    "steps_taken": None,
    "max_abs_pitch": "rad",
    "max_abs_roll": "rad",
    "final_cx": "m",
    "final_cz": "m",
    "final_heading_deg": "deg",
    "final_y": "m",
    "final_pitch": "rad",
    "final_roll": "rad",
    "last_status": None,
    "reached_goal": None,
}

#: Blocked-step counters by cause (their :class:`Status`), summing to ``blocked_steps``.
BLOCKED_BY_CAUSE = {
    "blocked_belly_strike": Status.BELLY_STRIKE,
    "blocked_too_steep": Status.TOO_STEEP,
    "blocked_no_ground": Status.NO_GROUND,
}


@dataclass
class SweepResult:
    """Per-route outcomes of :func:`sweep`, in the routes' order.

    Attributes:
        route_id: (R,) int64. start_cx, start_cz: (R,) float64 start centre [m], world;
            start_heading_deg: (R,) float32.
        distance: (R,) float32 path length of accepted steps [m].
        blocked_steps: (R,) int32 illegal proposals; by cause (``BLOCKED_BY_CAUSE``):
            blocked_belly_strike, blocked_too_steep, blocked_no_ground (a corner off the map
            or over a hole), (R,) int32 each. steps_taken: (R,) int32 steps tried (< steps for
            routes that reached their goal).
        max_abs_pitch, max_abs_roll: (R,) float32 over accepted poses and a legal start [rad].
        final_cx, final_cz: (R,) float64 final centre [m], world; final_heading_deg: (R,)
            float32 [deg].
        final_y, final_pitch, final_roll: (R,) float32 pose of the last accepted position
            [m, rad, rad]; NaN if the route never stood legally.
        last_status: (R,) int32 :class:`Status` of the last try (the start, with no step).
        reached_goal: (R,) bool, the last waypoint was passed.
        trajectory: :class:`Trajectory` or ``None``.
        steps, dt, seed, device: the sweep's settings. seconds: wall time of the stepping [s].
        provenance: what made it (``result.provenance``: scene name and hash, options, device,
            version, seed), written into Parquet files.
    """

    route_id: np.ndarray
    start_cx: np.ndarray
    start_cz: np.ndarray
    start_heading_deg: np.ndarray
    distance: np.ndarray
    blocked_steps: np.ndarray
    blocked_belly_strike: np.ndarray
    blocked_too_steep: np.ndarray
    blocked_no_ground: np.ndarray
    steps_taken: np.ndarray
    max_abs_pitch: np.ndarray
    max_abs_roll: np.ndarray
    final_cx: np.ndarray
    final_cz: np.ndarray
    final_heading_deg: np.ndarray
    final_y: np.ndarray
    final_pitch: np.ndarray
    final_roll: np.ndarray
    last_status: np.ndarray
    reached_goal: np.ndarray
    trajectory: Trajectory | None = None
    steps: int = 0
    dt: float = 0.0
    seed: int = 0
    device: str = ""
    seconds: float = 0.0
    extra: dict = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.route_id)

    def __repr__(self) -> str:
        return (
            f"SweepResult({len(self):,} routes x {self.steps} steps (dt {self.dt:g} s, seed "
            f"{self.seed}) on {self.device or '?'}: blocked {100 * self.blocked_fraction:.2f} %, "
            f"{self.seconds:.2f} s"
            + (
                f", trajectory every {self.trajectory.record_every} steps"
                if self.trajectory
                else ""
            )
            + ")"
        )

    def blocked_pct_by_cause(self) -> dict[str, float]:
        """Blocked steps of each cause (``BLOCKED_BY_CAUSE``'s status names) as % of the steps
        tried."""
        total = self.route_steps
        return {
            status.name: 100.0 * float(getattr(self, k).sum(dtype=np.int64)) / total
            if total
            else 0.0
            for k, status in BLOCKED_BY_CAUSE.items()
        }

    @property
    def route_steps(self) -> int:
        """Steps tried over all routes."""
        return int(self.steps_taken.sum(dtype=np.int64))

    @property
    def blocked_fraction(self) -> float:
        """Blocked steps / steps tried (0 with none tried)."""
        total = self.route_steps
        return float(self.blocked_steps.sum(dtype=np.int64)) / total if total else 0.0

    def to_pandas(self):
        """One row per route (columns ``RESULT_COLUMNS``; ``last_status`` as its name)."""
        import pandas as pd

        cols = {k: getattr(self, k) for k in RESULT_COLUMNS}
        names = {int(s): s.name for s in Status}
        cols["last_status"] = pd.Categorical(
            [names.get(int(s), str(int(s))) for s in self.last_status],
            categories=[s.name for s in Status],
        )
        return pd.DataFrame(cols)

    def to_parquet(self, path: str | Path) -> None:
        """Write :meth:`to_pandas` to a Parquet file: units in the Arrow field metadata
        (``RESULT_COLUMNS``), :attr:`provenance` and steps, dt, seed in the schema metadata
        (``warp_terrain.<key>``, JSON)."""
        from .result import write_parquet

        meta = {**self.provenance, "steps": self.steps, "dt": self.dt, "seed": self.seed}
        write_parquet(self.to_pandas(), path, RESULT_COLUMNS, meta)

    def summary(self) -> dict[str, float]:
        """Headline numbers, rounded, each key naming its unit: routes, route-steps, stepping
        seconds, rate, blocked % of the steps tried (3 significant digits; all, and by cause:
        ``blocked_<status>_pct``), goals %, mean distance [m], pitch/roll percentiles [deg]
        (2 decimals)."""
        out: dict[str, float] = {
            "routes": len(self),
            "route_steps": self.route_steps,
            "seconds": round(self.seconds, 3),
            "route_steps_per_s": round(self.route_steps / self.seconds)
            if self.seconds > 0
            else math.nan,
            "blocked_pct": _sig(100.0 * self.blocked_fraction),
            **{
                f"blocked_{name.lower()}_pct": _sig(pct)
                for name, pct in self.blocked_pct_by_cause().items()
            },
            "reached_goal_pct": round(100.0 * float(np.mean(self.reached_goal)), 2)
            if len(self)
            else 0.0,
            "mean_distance_m": round(float(np.mean(self.distance)), 2) if len(self) else 0.0,
        }
        for name, a in (("max_pitch", self.max_abs_pitch), ("max_roll", self.max_abs_roll)):
            deg = np.degrees(a.astype(np.float64))
            for q in (50, 90, 99, 100):
                p = round(float(np.percentile(deg, q)), 2) if len(deg) else math.nan
                out[f"{name}_p{q}_deg"] = p
        return out


def sweep_options(
    *,
    steps: Any,
    dt: Any,
    seed: Any = 0,
    record_every: Any = 0,
    workers: Any = None,
    chunk_steps: Any = DEFAULT_CHUNK_STEPS,
    chunk_routes: Any = None,
    samples: Any = 16,
    tol: Any = 1e-4,
    hull_check: Any = False,
    hull_grid: Any = 4,
    max_record_bytes: Any = DEFAULT_MAX_RECORD_BYTES,
) -> dict[str, Any]:
    """Every option of :func:`sweep` checked and normalised: the one check that ``sweep``, the
    Ray engine and ``warp-terrain sweep`` share (before any scene is built or task started).

    Bounds: ``steps`` and ``chunk_steps`` in [0 / 1, ``MAX_STEPS`` = 2**30] (the kernel's
    step counter is int32), ``record_every`` in [0, steps], ``chunk_routes`` in
    [1, 2**31 - 1], ``workers`` in [1, 1024], ``max_record_bytes`` >= 0, the table options as
    :func:`warp_terrain.evaluate.check_table_options`. TypeError for a wrong type, ValueError
    naming the bound otherwise.

    Returns:
        The options as keyword arguments of :func:`sweep` (``seed`` kept as given).
    """
    steps = int_option("steps", steps, 0, MAX_STEPS)
    if isinstance(dt, bool) or not isinstance(dt, (int, float, np.integer, np.floating)):
        raise TypeError(f"dt must be a number of seconds, got {dt!r}")
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a finite number > 0 s, got {dt!r}")
    _seed_value(seed)
    record_every = int_option("record_every", record_every, 0, MAX_STEPS)
    if record_every > steps:
        raise ValueError(
            f"record_every={record_every} is more than steps={steps}: nothing to record"
        )
    if workers is not None:
        workers = _cpu_workers(workers)
    if chunk_routes is not None:
        chunk_routes = int_option("chunk_routes", chunk_routes, 1, MAX_CHUNK_ROUTES)
    samples, tol, hull_check, hull_grid = check_table_options(samples, tol, hull_check, hull_grid)
    return dict(
        steps=steps,
        dt=float(dt),
        seed=seed if isinstance(seed, int) else int(seed),
        record_every=record_every,
        workers=workers,
        chunk_steps=int_option("chunk_steps", chunk_steps, 1, MAX_STEPS),
        chunk_routes=chunk_routes,
        samples=samples,
        tol=tol,
        hull_check=hull_check,
        hull_grid=hull_grid,
        max_record_bytes=int_option("max_record_bytes", max_record_bytes, 0),
    )


def check_record_memory(n: int, options: dict[str, Any]) -> None:
    """ValueError when recording ``n`` routes' trajectories needs more than
    ``max_record_bytes`` (checked before anything runs)."""
    record_every, steps = options["record_every"], options["steps"]
    n_rec = steps // record_every if record_every else 0
    need = n * n_rec * RECORD_BYTES
    if record_every and need > options["max_record_bytes"]:
        raise ValueError(
            f"record_every={record_every} records {n_rec} points for each of {n} routes: "
            f"{need:,} bytes ({need / 2**30:.2f} GiB) needed, more than max_record_bytes="
            f"{options['max_record_bytes']:,}; record less often (larger record_every), sweep "
            "fewer routes, or raise max_record_bytes"
        )


def sweep(
    scene: Scene,
    routes: Routes,
    *,
    steps: int,
    dt: float,
    device: str | None = None,
    seed: int = 0,
    record_every: int = 0,
    workers: int | None = None,
    chunk_steps: int = DEFAULT_CHUNK_STEPS,
    chunk_routes: int | None = None,
    samples: int = 16,
    tol: float = 1e-4,
    hull_check: bool = False,
    hull_grid: int = 4,
    max_record_bytes: int = DEFAULT_MAX_RECORD_BYTES,
    progress: bool | Callable[[int], Any] = False,
    engine: str = "local",
    address: str | None = None,
    checkpoint_dir: str | Path | None = None,
    resume: bool = False,
    max_retries: int = 3,
) -> SweepResult:
    """Step every route ``steps`` times (SPEC §10), all routes in parallel.

    Each step aims at the current waypoint (if any), adds the seeded heading noise, proposes
    ``c + v·dt·(cos ψ, sin ψ)`` and evaluates it like :func:`warp_terrain.evaluate`. A legal
    proposal is accepted; an illegal one keeps the previous centre, pose *and heading (before
    this step's noise)*, counts a blocked step and, with ``block_turn_deg``, turns the heading
    by a seeded U(-b, b) that the next try uses as is (no re-aiming). Passing the last waypoint
    stops the route. Full rule: ``warp_terrain/kernels/sweep.py``.

    Args:
        scene: the terrain.
        routes: :class:`Routes` (starts, vehicles, steering).
        steps: steps per route, 0..2**30. dt: step duration [s], > 0. Every option is
            checked by :func:`sweep_options` before anything runs.
        device: ``"cpu"``, ``"cuda:N"`` or ``None`` (CUDA if present, else CPU).
        seed: the sweep's seed (any int; taken mod 2**32). With the route ids it fixes every
            random draw.
        record_every: record the pose every this many steps (0: no trajectory).
        workers: CPU threads (default all cores). Never changes a result.
        chunk_steps: steps per launch (the progress bar moves between launches).
        chunk_routes: routes per launch (bounds device memory).
        samples, tol, hull_check, hull_grid: as for :func:`warp_terrain.evaluate`.
        max_record_bytes: trajectory memory limit, checked before anything runs.
        progress: ``True`` for a tqdm bar, or a callable given the route-steps done so far
            after every launch.
        engine: ``"local"`` (this process) or ``"ray"``: chunks of ``chunk_routes`` routes run
            as Ray tasks, one CPU core (``workers`` cores) or one GPU each, merged into the
            same result (:func:`warp_terrain.distributed.sweep_ray`; needs
            ``pip install "warp-terrain[ray]"``).
        address, checkpoint_dir, resume, max_retries: Ray engine only: the cluster to connect
            to, the folder finished chunks are saved to, load those and run only the missing
            ones, task retries after a worker died.

    Returns:
        :class:`SweepResult` with numpy arrays in the routes' order.
    """
    check_scene(scene)
    if not isinstance(routes, Routes):
        raise TypeError(f"routes must be a warp_terrain.Routes, got {type(routes).__name__}")
    if engine not in ("local", "ray"):
        raise ValueError(f'engine must be "local" or "ray", got {engine!r}')
    # the options every engine and device shard passes on unchanged
    options = sweep_options(
        steps=steps,
        dt=dt,
        seed=seed,
        record_every=record_every,
        workers=workers,
        chunk_steps=chunk_steps,
        chunk_routes=chunk_routes,
        samples=samples,
        tol=tol,
        hull_check=hull_check,
        hull_grid=hull_grid,
        max_record_bytes=max_record_bytes,
    )
    check_record_memory(len(routes), options)
    if engine == "ray":
        from .distributed import sweep_ray

        result = sweep_ray(
            scene,
            routes,
            device=device,
            progress=progress,
            address=address,
            checkpoint_dir=checkpoint_dir,
            resume=resume,
            max_retries=max_retries,
            **options,
        )
        return _traced(result, scene, routes, options, engine)
    if address is not None or checkpoint_dir is not None or resume:
        raise ValueError('address, checkpoint_dir and resume need engine="ray"')
    devices = _device_list(device)
    if len(devices) > 1:
        return _traced(
            _sweep_devices(scene, routes, devices, progress, options), scene, routes, options
        )
    dev = devices[0]
    steps, record_every = options["steps"], options["record_every"]
    chunk_steps = min(options["chunk_steps"], max(steps, 1))  # step + chunk stays in int32
    n = len(routes)
    n_rec = steps // record_every if record_every else 0
    seed_i32 = _seed_i32(seed)
    chunk = options["chunk_routes"] or DEFAULT_CHUNK_ROUTES["cuda" if dev.is_cuda else "cpu"]
    n_workers = 1 if dev.is_cuda else _cpu_workers(workers)

    host = _HostRoutes(routes, n_rec, scene)
    plan = _Plan(
        scene=scene,
        device=dev,
        steps=steps,
        dt=float(dt),
        seed=seed_i32,
        record_every=record_every,
        n_rec=n_rec,
        chunk_steps=chunk_steps,
        samples=options["samples"],
        tol=options["tol"],
        hull_grid=options["hull_grid"] if options["hull_check"] else 0,
    )
    device_scene(scene, dev)  # build the scene's BVHs before threads or capture
    for kernel in (init_kernel, sweep_kernel, advance_kernel):
        wp.load_module(kernel.module, device=dev)

    bounds = shard_bounds(n, chunk, n_workers * _shards_per_worker(n * steps, n_workers))
    bar, report = _progress(progress, n * steps)
    start_time = time.perf_counter()
    try:
        if n_workers > 1 and len(bounds) > 1:
            # Threads take shards as they come free (a blocked route ends early, so shards
            # differ in cost); each thread keeps one runner's buffers.
            queue = SimpleQueue()
            for b in bounds:
                queue.put(b)
            threads = min(n_workers, len(bounds))
            list(worker_pool(n_workers).map(
                lambda _: _Runner(plan, host, bounds).run_queue(queue, report), range(threads)
            ))  # fmt: skip
        elif bounds:
            _Runner(plan, host, bounds).run(report)
        wp.synchronize_device(dev)
    finally:
        if bar is not None:
            bar.close()
    seconds = time.perf_counter() - start_time
    return _traced(host.result(routes, plan, seed, dev.alias, seconds), scene, routes, options)


# -- implementation ----------------------------------------------------------------------------


def _traced(
    result: SweepResult, scene: Scene, routes: Routes, options: dict, engine: str = "local"
) -> SweepResult:
    """``result`` with its :attr:`~SweepResult.provenance`: scene, options (with the routes'
    shared settings, or ``"per route"``), device, versions, seed."""
    from .result import provenance

    shared = {
        k: float(getattr(routes, k)[0]) if len(getattr(routes, k)) == 1 else "per route"
        for k in ROUTE_FIELDS
        if k not in ("cx", "cz", "heading_deg")
    }
    opts = {
        k: v
        for k, v in options.items()
        if k not in ("seed", "workers", "max_record_bytes", "chunk_steps", "chunk_routes")
    }
    opts.update(engine=engine, routes=len(routes), **shared)
    result.provenance = provenance(scene, result.device, opts, seed=options["seed"])
    return result


def _shards_per_worker(route_steps: int, n_workers: int) -> int:
    """Shards per CPU thread: up to ``SHARDS_PER_WORKER`` while each keeps
    ``MIN_SHARD_ROUTE_STEPS`` of work."""
    if n_workers <= 1:
        return 1
    return max(1, min(SHARDS_PER_WORKER, route_steps // (n_workers * MIN_SHARD_ROUTE_STEPS)))


@dataclass
class _Plan:
    scene: Scene
    device: Any
    steps: int
    dt: float
    seed: int
    record_every: int
    n_rec: int
    chunk_steps: int
    samples: int
    tol: float
    hull_grid: int


class _HostRoutes:
    """Kernel inputs broadcast to R routes, and host result buffers the runners fill."""

    def __init__(self, routes: Routes, n_rec: int, scene: Scene) -> None:
        n = len(routes)
        self.scene = scene
        params = np.zeros(n, dtype=RouteParams.numpy_dtype())
        params["route_id"] = routes.route_id.astype(np.int32)
        for k, name in (
            ("speed", "speed"),
            ("length", "length"),
            ("width", "width"),
            ("clearance", "clearance"),
            ("heading_noise", "heading_noise_deg"),
            ("block_turn", "block_turn_deg"),
            ("waypoint_radius", "waypoint_radius"),
        ):
            params[k] = routes.field(name)
        params["max_pitch"] = np.radians(routes.field("max_pitch_deg"))
        params["max_roll"] = np.radians(routes.field("max_roll_deg"))
        params["waypoint_count"] = routes.field("waypoint_count")
        self.params = params
        # world -> the scene's local float32 frame (#15): starts and waypoints
        start_x, start_z = scene.to_local(routes.field("cx"), routes.field("cz"))
        self.start = np.ascontiguousarray(
            np.stack([start_x, start_z, routes.field("heading_deg")], axis=1), np.float32
        )
        self.waypoints = np.zeros((1, 1, 2), np.float32)
        if routes.waypoints is not None:
            self.waypoints = np.ascontiguousarray(
                np.stack(scene.to_local(routes.waypoints[..., 0], routes.waypoints[..., 1]), -1)
            )
        self.state = np.zeros(n, dtype=RouteState.numpy_dtype())
        self.traj = np.zeros((n, n_rec, TRAJ_VALUES), np.float32)
        self.traj_blocked = np.zeros((n, n_rec), np.uint8)

    def result(self, routes: Routes, plan: _Plan, seed: int, device: str, seconds: float):
        s = self.state
        to_world, height_to_world = self.scene.to_world, self.scene.height_to_world  # (#15)
        traj = None
        if plan.record_every:
            t = self.traj
            traj_x, traj_z = to_world(t[:, :, 0], t[:, :, 1])
            traj = Trajectory(
                record_every=plan.record_every,
                step=plan.record_every * np.arange(1, plan.n_rec + 1),
                cx=traj_x,
                cz=traj_z,
                y=height_to_world(t[:, :, 2]),
                pitch=np.ascontiguousarray(t[:, :, 3]),
                roll=np.ascontiguousarray(t[:, :, 4]),
                blocked=self.traj_blocked.astype(bool),
            )
        f32 = np.float32
        final_x, final_z = to_world(s["cx"], s["cz"])
        return SweepResult(
            route_id=routes.route_id.copy(),
            start_cx=routes.field("cx").copy(),
            start_cz=routes.field("cz").copy(),
            start_heading_deg=self.start[:, 2].copy(),
            distance=s["distance"].astype(f32),
            blocked_steps=s["blocked"].astype(np.int32),
            blocked_belly_strike=s["blocked_belly"].astype(np.int32),
            blocked_too_steep=s["blocked_steep"].astype(np.int32),
            blocked_no_ground=s["blocked_no_ground"].astype(np.int32),
            steps_taken=s["steps_taken"].astype(np.int32),
            max_abs_pitch=s["max_pitch"].astype(f32),
            max_abs_roll=s["max_roll"].astype(f32),
            final_cx=final_x,
            final_cz=final_z,
            final_heading_deg=s["heading"].astype(f32),
            final_y=height_to_world(s["y"]),
            final_pitch=s["pitch"].astype(f32),
            final_roll=s["roll"].astype(f32),
            last_status=s["status"].astype(np.int32),
            reached_goal=s["done"].astype(bool),
            trajectory=traj,
            steps=plan.steps,
            dt=plan.dt,
            seed=int(seed),
            device=device,
            seconds=seconds,
        )


class _Runner:
    """Device buffers for one worker; runs its route shards one after another.

    Buffers are allocated once at the largest shard's size and reused, so a CUDA graph
    captured for one shard size replays for every shard of that size.
    """

    def __init__(self, plan: _Plan, host: _HostRoutes, bounds: list[tuple[int, int]]) -> None:
        self.plan = plan
        self.host = host
        self.bounds = bounds
        dev = plan.device
        cap = max(b - a for a, b in bounds)
        self.params = wp.empty(cap, dtype=RouteParams, device=dev)
        self.start = wp.empty(cap, dtype=wp.vec3, device=dev)
        self.state = wp.empty(cap, dtype=RouteState, device=dev)
        rec = cap if plan.n_rec else 0
        self.traj = wp.empty((rec, plan.n_rec, TRAJ_VALUES), dtype=float, device=dev)
        self.traj_blocked = wp.empty((rec, plan.n_rec), dtype=wp.uint8, device=dev)
        self.step_begin = wp.zeros(1, dtype=int, device=dev)
        # Waypoints shared by all routes (one row) are uploaded once; per-route rows per shard.
        self.per_route_waypoints = len(host.waypoints) > 1
        if self.per_route_waypoints:
            self.waypoints = wp.empty((cap, host.waypoints.shape[1]), dtype=wp.vec2, device=dev)
        else:
            self.waypoints = wp.array(host.waypoints, dtype=wp.vec2, device=dev)
        self.graphs: dict[int, Any] = {}
        self.ds = device_scene(plan.scene, dev)

    def run(self, report: Callable[[int], None]) -> None:
        for start, stop in self.bounds:
            self._run_shard(start, stop, report)

    def run_queue(self, queue: SimpleQueue, report: Callable[[int], None]) -> None:
        """Run shards taken from ``queue`` until it is empty (one of several threads)."""
        while True:
            try:
                start, stop = queue.get_nowait()
            except Empty:
                return
            self._run_shard(start, stop, report)

    def _run_shard(self, start: int, stop: int, report: Callable[[int], None]) -> None:
        plan, host, dev, m = self.plan, self.host, self.plan.device, stop - start
        wp.copy(self.params[:m], wp.array(host.params[start:stop], dtype=RouteParams, device="cpu"))
        wp.copy(self.start[:m], wp.array(host.start[start:stop], dtype=wp.vec3, device="cpu"))
        wps = self.waypoints
        if self.per_route_waypoints:
            wps = self.waypoints[:m]
            wp.copy(wps, wp.array(host.waypoints[start:stop], dtype=wp.vec2, device="cpu"))
        terrain = [self.ds.terrain, table_options(plan.samples, plan.tol, plan.hull_grid)]
        wp.launch(
            init_kernel,
            dim=m,
            inputs=[*terrain, self.params[:m], self.start[:m], wps],
            outputs=[self.state[:m]],
            device=dev,
        )
        self.step_begin.zero_()

        traj, traj_blocked = self.traj, self.traj_blocked  # empty without recording
        if plan.n_rec:
            traj, traj_blocked = self.traj[:m], self.traj_blocked[:m]

        def launch_chunk() -> None:
            wp.launch(
                sweep_kernel,
                dim=m,
                inputs=[
                    *terrain,
                    plan.seed,
                    plan.steps,
                    plan.chunk_steps,
                    plan.dt,
                    self.step_begin,
                    plan.record_every,
                    self.params[:m],
                    wps,
                    self.state[:m],
                ],
                outputs=[traj, traj_blocked],
                device=dev,
            )
            wp.launch(advance_kernel, dim=1, inputs=[self.step_begin, plan.chunk_steps], device=dev)

        graph = None
        if dev.is_cuda:
            graph = self.graphs.get(m)
            if graph is None:
                with wp.ScopedCapture(device=dev) as capture:
                    launch_chunk()
                graph = self.graphs[m] = capture.graph
        for k0 in range(0, plan.steps, plan.chunk_steps):
            if graph is not None:
                wp.capture_launch(graph)
            else:
                launch_chunk()
            if dev.is_cuda:
                wp.synchronize_device(dev)
            report(m * (min(k0 + plan.chunk_steps, plan.steps) - k0))
        host.state[start:stop] = self.state[:m].numpy()
        if plan.n_rec:
            host.traj[start:stop] = self.traj[:m].numpy()
            host.traj_blocked[start:stop] = self.traj_blocked[:m].numpy()


def _device_list(device) -> list:
    """``device`` as a list of Warp devices: one, a list/tuple of them, or ``"cuda:all"``."""
    if isinstance(device, (list, tuple)):
        if not device:
            raise ValueError("device list is empty")
        return [resolve_device(d) for d in device]
    if device == "cuda:all":
        cuda = [d for d in wp.get_devices() if d.is_cuda]
        if not cuda:
            raise ValueError('device "cuda:all": no CUDA device here')
        return cuda
    return [resolve_device(device)]


def _sweep_devices(scene, routes: Routes, devices: list, progress, kw: dict) -> SweepResult:
    """One sweep over several devices: consecutive route shards, one thread per device.

    Route ids travel with the shards and every draw depends on (seed, route id, step), so the
    merged result equals a one-device run on the same kind of device. CPU entries share the
    cores: each gets ``workers // (number of CPU entries)`` threads (at least 1).
    """
    from concurrent.futures import ThreadPoolExecutor

    n = len(routes)
    if n < len(devices):  # fewer routes than devices: one route a device, the rest idle
        devices = devices[: max(n, 1)]
    edges = np.linspace(0, n, len(devices) + 1).round().astype(int)
    n_cpu = len({d.alias for d in devices if not d.is_cuda})
    cpu_workers = max(1, _cpu_workers(kw["workers"]) // max(n_cpu, 1))
    bar, report = _progress(progress, n * kw["steps"])

    def run_shard(k: int) -> SweepResult:
        done = [0]

        def shard_progress(total_done: int) -> None:
            report(total_done - done[0])
            done[0] = total_done

        args = dict(kw, workers=None if devices[k].is_cuda else cpu_workers)
        shard = routes[int(edges[k]) : int(edges[k + 1])]
        return sweep(scene, shard, device=devices[k], progress=shard_progress, **args)

    # one thread per distinct device; a device named twice runs its shards one after the
    # other (a CUDA stream captures one graph at a time)
    by_device: dict[str, list[int]] = {}
    for k, d in enumerate(devices):
        by_device.setdefault(d.alias, []).append(k)

    def run_device(shards: list[int]) -> list[tuple[int, SweepResult]]:
        return [(k, run_shard(k)) for k in shards]

    start = time.perf_counter()
    try:
        with ThreadPoolExecutor(len(by_device)) as pool:
            done_parts = dict(p for ps in pool.map(run_device, by_device.values()) for p in ps)
        parts = [done_parts[k] for k in range(len(devices))]
    finally:
        if bar is not None:
            bar.close()
    result = merge_results(parts, time.perf_counter() - start)
    result.device = ",".join(d.alias for d in devices)
    return result


def _sig(x: float, digits: int = 3) -> float:
    """``x`` rounded to ``digits`` significant digits."""
    return float(f"{x:.{digits}g}")


def _seed_value(seed: Any) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be an integer, got {seed!r}")
    return int(seed) % 2**32


def _seed_i32(seed: Any) -> int:
    """``seed mod 2**32`` as the int32 with the same bits (Warp's ``int``)."""
    s = _seed_value(seed)
    return s - 2**32 if s >= 2**31 else s


def _float_field(name: str, value: Any) -> np.ndarray:
    return numeric_field(name, value, owner="route", inf_ok=("max_pitch_deg", "max_roll_deg"))


def _int_field(name: str, value: Any) -> np.ndarray:
    a = np.asarray(value)
    if a.ndim == 0:
        a = a.reshape(1)
    if a.ndim != 1 or len(a) == 0:
        raise ValueError(f"route field {name!r} must be a scalar or non-empty 1-D, got {a.shape}")
    if not np.issubdtype(a.dtype, np.integer):
        raise TypeError(f"route field {name!r} must be integers, got dtype {a.dtype}")
    return a.astype(np.int64)


def _check(name: str, a: np.ndarray, ok: np.ndarray, what: str) -> None:
    check_field(name, a, ok, what, owner="route")


def merge_results(parts: list[SweepResult], seconds: float) -> SweepResult:
    """Concatenate sweeps of consecutive route shards, in order, into one result."""
    first = parts[0]
    cols = {k: np.concatenate([getattr(p, k) for p in parts]) for k in RESULT_COLUMNS}
    traj = None
    if first.trajectory is not None:
        t = first.trajectory
        traj = Trajectory(
            record_every=t.record_every,
            step=t.step.copy(),
            **{k: np.concatenate([getattr(p.trajectory, k) for p in parts]) for k in TRAJ_FIELDS},
        )
    return SweepResult(
        **cols,
        trajectory=traj,
        steps=first.steps,
        dt=first.dt,
        seed=first.seed,
        device=first.device,
        seconds=seconds,
    )
