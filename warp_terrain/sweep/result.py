"""Per-route outcomes of a sweep: :class:`SweepResult`, its :class:`Trajectory`, its table
and files, and merging the results of route shards."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..enums import Status
from ..gis import (
    GEOMETRY_COLUMN,
    Geometry,
    crs_unit_of,
    easting_northing,
    gis_columns,
    gis_units,
)
from ..kernels.sweep import RECORD_BYTES  # noqa: F401 (re-exported; the kernels' record layout)
from ..result import provenance, write_parquet
from ..scene import Scene
from .routes import ROUTE_FIELDS, Routes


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
    "blocked_collision": None,
    "blocked_headroom": None,
    "steps_taken": None,
    "max_abs_pitch": "rad",
    "max_abs_roll": "rad",
    "final_cx": "m",
    "final_cz": "m",
    "final_heading_deg": "deg",
    "final_pose_heading_deg": "deg",
    "final_y": "m",
    "final_pitch": "rad",
    "final_roll": "rad",
    "last_status": None,
    "reached_goal": None,
}


def gis_result_columns(unit_m: float = 1.0) -> dict[str, str]:
    """Columns that follow ``RESULT_COLUMNS`` on a georeferenced scene
    (:mod:`warp_terrain.gis`: easting = x, northing = -z, azimuth = heading + 90 mod 360),
    with their units in a CRS of ``unit_m`` metres a unit."""
    return {**gis_units(unit_m, "start_"), **gis_units(unit_m, "final_")}


#: :func:`gis_result_columns` of a metre CRS.
GIS_COLUMNS: dict[str, str] = gis_result_columns()

#: The GeoParquet column of each route's line (with a trajectory; :meth:`SweepResult.route_lines`).
ROUTE_COLUMN = "route"

#: Blocked-step counters by cause (their :class:`Status`), summing to ``blocked_steps``.
BLOCKED_BY_CAUSE = {
    "blocked_belly_strike": Status.BELLY_STRIKE,
    "blocked_too_steep": Status.TOO_STEEP,
    "blocked_no_ground": Status.NO_GROUND,
    "blocked_collision": Status.COLLISION,
    "blocked_headroom": Status.HEADROOM,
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
            or over a hole), blocked_collision (an obstacle, a tree or another route, SPEC
            §12), blocked_headroom (SPEC §13: a roof within hull_height), (R,) int32 each.
            steps_taken: (R,) int32 steps tried (< steps for
            routes that reached their goal).
        max_abs_pitch, max_abs_roll: (R,) float32 over accepted poses and a legal start [rad].
        final_cx, final_cz: (R,) float64 final centre [m], world; final_heading_deg: (R,)
            float32 [deg], the heading the next step would try (turned after a blocked step);
            final_pose_heading_deg: (R,) float32 heading of the last accepted pose [deg] (the
            footprint the route stands on; the start heading if it never moved).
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
    blocked_collision: np.ndarray
    blocked_headroom: np.ndarray
    steps_taken: np.ndarray
    max_abs_pitch: np.ndarray
    max_abs_roll: np.ndarray
    final_cx: np.ndarray
    final_cz: np.ndarray
    final_heading_deg: np.ndarray
    final_pose_heading_deg: np.ndarray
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

    @property
    def crs(self) -> str | None:
        """The scene's CRS (``provenance["crs"]``) when it is georeferenced, else ``None``."""
        return self.provenance.get("crs")

    def to_pandas(self):
        """One row per route (columns ``RESULT_COLUMNS``; ``last_status`` as its name); on a
        georeferenced scene (:attr:`crs`) then ``GIS_COLUMNS``: start and final easting,
        northing [m] and azimuth [deg clockwise from north] (:mod:`warp_terrain.gis`)."""
        import pandas as pd

        cols = {k: getattr(self, k) for k in RESULT_COLUMNS}
        names = {int(s): s.name for s in Status}
        cols["last_status"] = pd.Categorical(
            [names.get(int(s), str(int(s))) for s in self.last_status],
            categories=[s.name for s in Status],
        )
        if self.crs is not None:
            unit = crs_unit_of(self)
            for end in ("start", "final"):
                cols.update(gis_columns(f"{end}_", *(getattr(self, f"{end}_{k}")
                                                     for k in ("cx", "cz", "heading_deg")), unit))  # fmt: skip
        return pd.DataFrame(cols)

    def to_parquet(self, path: str | Path) -> None:
        """Write :meth:`to_pandas` to a Parquet file: units in the Arrow field metadata
        (``RESULT_COLUMNS``, ``GIS_COLUMNS``), :attr:`provenance` and steps, dt, seed in the
        schema metadata (``warp_terrain.<key>``, JSON). On a georeferenced scene the file is
        GeoParquet in the scene's CRS: ``geometry`` (the primary column) holds each route's
        final position as a point (easting, northing), which every sweep has; with a
        trajectory, ``route`` holds its line (:meth:`route_lines`)."""
        meta = {**self.provenance, "steps": self.steps, "dt": self.dt, "seed": self.seed}
        df = self.to_pandas()
        geometry = None
        if self.crs is not None:
            geometry = {GEOMETRY_COLUMN: Geometry.points(
                self.crs, df["final_easting"].to_numpy(), df["final_northing"].to_numpy()
            )}  # fmt: skip
            if self.trajectory is not None:
                geometry[ROUTE_COLUMN] = Geometry.lines(self.crs, *self.route_lines())
        unit = crs_unit_of(self)
        units = {**RESULT_COLUMNS, **gis_result_columns(unit)}
        write_parquet(df, path, units, meta, geometry)

    def route_lines(self) -> tuple[np.ndarray, np.ndarray]:
        """(R, P) float64 easting and northing [m] of each route's line: the start, every
        recorded point of :attr:`trajectory`, and the final position when the last step was
        not recorded (``steps`` not a multiple of ``record_every``)."""
        t = self.trajectory
        xs = [self.start_cx[:, None], t.cx]
        zs = [self.start_cz[:, None], t.cz]
        if len(t.step) == 0 or t.step[-1] != self.steps:
            xs.append(self.final_cx[:, None])
            zs.append(self.final_cz[:, None])
        x, z = np.concatenate(xs, axis=1), np.concatenate(zs, axis=1)
        return easting_northing(x, z, crs_unit_of(self))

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


def _sig(x: float, digits: int = 3) -> float:
    """``x`` rounded to ``digits`` significant digits."""
    return float(f"{x:.{digits}g}")


def _setting(a: np.ndarray) -> float | str | None:
    """A routes' column in the provenance: its shared value (NaN, a SPEC §13 field that is
    off: ``None``, so that provenances compare equal), or ``"per route"``."""
    if len(a) != 1:
        return "per route"
    v = float(a[0])
    return None if math.isnan(v) else v


def with_provenance(
    result: SweepResult, scene: Scene, routes: Routes, options, engine: str = "local"
) -> SweepResult:
    """``result`` with its :attr:`~SweepResult.provenance`: scene, options (a
    :class:`~warp_terrain.options.SweepOptions`, with the routes' shared settings, or
    ``"per route"``), device, versions, seed."""
    shared = {
        k: _setting(getattr(routes, k))
        for k in ROUTE_FIELDS
        if k not in ("cx", "cz", "heading_deg")
    }
    # what changes a result (not: seed, which has its own key; workers, chunking, memory)
    opts = {k: getattr(options, k) for k in ("steps", "dt", "record_every")}
    opts.update(options.table_dict())
    opts.update(engine=engine, routes=len(routes), **shared)
    result.provenance = provenance(scene, result.device, opts, seed=options.seed)
    return result
