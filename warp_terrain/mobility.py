"""Mobility maps (issue #17): where a vehicle can stand, in which headings, over a terrain.

:func:`mobility_map` evaluates every lattice point of a region (cell centres, ``cell`` metres
apart) in each of ``headings`` evenly spaced headings ``h * 360 / H`` [deg] with the ordinary
evaluator (:func:`warp_terrain.evaluate_device`: SPEC §1-§9, the user's options and limits),
as one batched fleet built on the device (kernels/mobility.py) in chunks, and folds the
results into per-cell layers (:class:`MobilityMap`). :meth:`MobilityMap.reach` flood-fills the
cells a vehicle can reach from a start pose, on the device.

Grid convention: row ``r`` (0 .. nz-1) runs along +z, column ``q`` (0 .. nx-1) along +x; cell
(r, q) is the square ``[x0 + q cell, x0 + (q+1) cell] x [z0 + r cell, z0 + (r+1) cell]`` in
world coordinates and its lattice point (where the vehicle centre is put) is its centre. So
row 0 is the top of a true top view (z down the page) and, for a DEM scene (easting x,
northing -z), a north-up raster.

On a georeferenced (DEM) scene the lattice is the DEM's own pixel grid (:func:`map_grid`):
by default one cell per DEM pixel, centred on its sample, so a map's raster has the DEM's
transform and shape; a ``cell`` that is a whole number of pixels keeps its cell edges on pixel
edges; a region snaps outward to those edges.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
import warnings
from dataclasses import dataclass, field
from enum import IntEnum
from functools import cached_property
from typing import Any

import numpy as np
import warp as wp

from .checks import atomic_path, shown
from .conversions import to_kernel
from .device_scene import resolve_device
from .enums import Status
from .evaluate import evaluate_device
from .executor import Executor
from .kernels import mobility as mobility_kernels
from .options import (
    EvaluateOptions,
    TableOptions,
    check_chunk_size,
    check_scene,
    check_workers,
    int_option,
    resolve_options,
)
from .progress import reporting
from .result import DeviceResult, _json_safe, provenance, write_parquet
from .scene import Scene
from .vehicle import HEIGHT_FIELDS, VEHICLE_FIELDS, Vehicle

#: Most headings a map takes: the heading mask is one uint64 a cell (bit h = heading h).
MAX_HEADINGS = 64
#: Most lattice points of one map (cell indices are int32 in the kernels; the layers take
#: about 30 bytes a cell on the host).
MAX_CELLS = 2**28
#: Evaluations per launch (chunk) by device type: bounds device memory (~100 bytes each).
DEFAULT_CHUNK = {"cpu": 1 << 20, "cuda": 1 << 24}
#: Fewest evaluations a CPU worker thread gets in one piece of a chunk.
MIN_PIECE = 4096
#: Relaxation sweeps of :func:`reach_states` between reads of the "changed" flag.
SWEEPS_PER_CHECK = 8

#: The eight moves between neighbouring lattice points, (dq, dr) = (dx, dz) in cells, in the
#: order of their directions 0, 45, ..., 315 deg (heading convention: from +X toward +Z).
MOVES = ((1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1))

#: Units of the layers (files carry them).
LAYER_UNITS = {
    "legal_fraction": "1",
    "legal_count": "headings",
    "heading_mask": "bit h = heading h legal",
    "max_abs_pitch_deg": "deg",
    "max_abs_roll_deg": "deg",
    "cause": "warp_terrain.Status code",
    "feature": "feature index (-1: none)",
    "map_class": "MapClass code",
    "reachable": "bool",
}


class MapClass(IntEnum):
    """Class of a cell: in how many of the computed headings a vehicle may stand there."""

    NO_GO = 0  # no heading legal
    PARTIAL = 1  # some headings legal
    GO = 2  # every heading legal


#: Causes of illegal headings, in the order that breaks ties (the ``cause`` layer).
CAUSES = (
    Status.COLLISION,
    Status.BELLY_STRIKE,
    Status.TOO_STEEP,
    Status.NO_GROUND,
    Status.HEADROOM,
)


@dataclass(frozen=True)
class Grid:
    """The lattice of a map: ``nz`` rows along +z by ``nx`` columns along +x of ``cell``-metre
    cells from world corner ``(x0, z0)``, each evaluated in ``headings`` headings."""

    x0: float
    z0: float
    cell: float
    nx: int
    nz: int
    headings: int

    @property
    def xs(self) -> np.ndarray:
        """(nx,) float64 world x of the column centres [m]."""
        return self.x0 + (np.arange(self.nx) + 0.5) * self.cell

    @property
    def zs(self) -> np.ndarray:
        """(nz,) float64 world z of the row centres [m]."""
        return self.z0 + (np.arange(self.nz) + 0.5) * self.cell

    @property
    def headings_deg(self) -> np.ndarray:
        """(H,) float64 headings [deg]: ``h * 360 / H``."""
        return np.arange(self.headings) * (360.0 / self.headings)

    @property
    def bounds(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """``((x0, z0), (x1, z1))`` world corners of the lattice's cells [m]."""
        return (
            (self.x0, self.z0),
            (self.x0 + self.nx * self.cell, self.z0 + self.nz * self.cell),
        )

    @property
    def cells(self) -> int:
        return self.nx * self.nz

    def cell_of(self, x: float, z: float) -> tuple[int, int]:
        """``(r, q)`` of the cell holding world point (x, z); ValueError outside the grid."""
        q = math.floor((x - self.x0) / self.cell)
        r = math.floor((z - self.z0) / self.cell)
        if not (0 <= q < self.nx and 0 <= r < self.nz):
            (a, b), (c, d) = self.bounds
            raise ValueError(
                f"start ({x:g}, {z:g}) is outside the map's grid x [{a:g}, {c:g}], "
                f"z [{b:g}, {d:g}] m"
            )
        return r, q

    def heading_index(self, heading_deg: float) -> int:
        """The computed heading nearest ``heading_deg``."""
        return int(math.floor(heading_deg / (360.0 / self.headings) + 0.5)) % self.headings

    def as_dict(self) -> dict[str, Any]:
        return {
            "x0": self.x0,
            "z0": self.z0,
            "cell": self.cell,
            "nx": self.nx,
            "nz": self.nz,
            "headings": self.headings,
            "headings_deg": self.headings_deg.tolist(),
            "rows": "row r along +z: z = z0 + (r + 0.5) cell; column q: x = x0 + (q + 0.5) cell",
        }


@dataclass(repr=False)
class MobilityMap:
    """Where one vehicle type may stand on a region, per cell of :attr:`grid`.

    Layers, each (nz, nx), row r along +z, column q along +x (:class:`Grid`):

    * ``legal_fraction`` float32: share of the headings whose pose is legal (status OK).
    * ``legal_count`` int32: how many headings are legal.
    * ``heading_mask`` uint64: bit h set when heading h (``grid.headings_deg[h]``) is legal.
    * ``max_abs_pitch_deg``, ``max_abs_roll_deg`` float32: the largest |pitch| and |roll|
      over the legal headings [deg]; NaN where none is legal.
    * ``cause`` int8: the most frequent :class:`Status` of the illegal headings
      (COLLISION, BELLY_STRIKE, TOO_STEEP, NO_GROUND or HEADROOM; ties in that order); OK
      where every heading is legal.
    * ``feature`` int32: the feature governing the cell centre (SPEC §7), -1 for none.
    * :attr:`map_class`: :class:`MapClass` (GO: all headings legal, PARTIAL: some, NO_GO:
      none). ``reachable`` (bool, after :meth:`reach`): cells reached from the start.

    Attributes:
        vehicle, grid: what was mapped and where. provenance: scene, options, device,
            version (written into the files). seconds: ``evaluate`` (device work: the
            lattice fleet, the tables and the layers, synchronised) and ``total`` [s].
    """

    vehicle: Vehicle
    grid: Grid
    legal_fraction: np.ndarray
    legal_count: np.ndarray
    heading_mask: np.ndarray
    max_abs_pitch_deg: np.ndarray
    max_abs_roll_deg: np.ndarray
    cause: np.ndarray
    feature: np.ndarray
    provenance: dict[str, Any] = field(default_factory=dict)
    seconds: dict[str, float] = field(default_factory=dict)
    reachable: np.ndarray | None = None
    reach_start: dict[str, Any] | None = None

    def __repr__(self) -> str:
        g = self.grid
        shares = self.class_shares()
        text = ", ".join(f"{k} {v:.1%}" for k, v in shares.items())
        return (
            f"MobilityMap({self.vehicle.label}: {g.nz} x {g.nx} cells of {g.cell:g} m x "
            f"{g.headings} headings; {text})"
        )

    @cached_property
    def map_class(self) -> np.ndarray:
        """(nz, nx) uint8 :class:`MapClass` codes (made once: every layer view, picture and
        summary reads it)."""
        c = np.full(self.legal_count.shape, MapClass.PARTIAL, np.uint8)
        c[self.legal_count == 0] = MapClass.NO_GO
        c[self.legal_count == self.grid.headings] = MapClass.GO
        return c

    def legal(self, heading: int) -> np.ndarray:
        """(nz, nx) bool: heading index ``heading`` is legal."""
        if not 0 <= heading < self.grid.headings:
            raise ValueError(f"heading index must be in [0, {self.grid.headings}), got {heading}")
        return (self.heading_mask >> np.uint64(heading)) & np.uint64(1) == 1

    def class_shares(self) -> dict[str, float]:
        """Share of the cells (= of the area) in each class, GO first."""
        c = self.map_class
        return {m.name: float((c == m).mean()) for m in reversed(MapClass)}

    def layers(self) -> dict[str, np.ndarray]:
        """Every layer by name (see the class docstring), ``reachable`` when computed."""
        out = {
            "legal_fraction": self.legal_fraction,
            "legal_count": self.legal_count,
            "heading_mask": self.heading_mask,
            "max_abs_pitch_deg": self.max_abs_pitch_deg,
            "max_abs_roll_deg": self.max_abs_roll_deg,
            "cause": self.cause,
            "feature": self.feature,
            "map_class": self.map_class,
        }
        if self.reachable is not None:
            out["reachable"] = self.reachable
        return out

    def summary(self):
        """A DataFrame, one row per class (GO, PARTIAL, NO_GO) and per cause of illegal
        headings (cells whose dominant cause it is), with ``cells``, ``area_m2`` and ``share``
        of the region's area; a ``REACHABLE`` row after :meth:`reach`."""
        import pandas as pd

        g = self.grid
        area = g.cell * g.cell
        rows = []
        c = self.map_class
        for m in reversed(MapClass):
            rows.append(("class", m.name, int((c == m).sum())))
        for s in CAUSES:
            rows.append(("cause", s.name, int((self.cause == s).sum())))
        if self.reachable is not None:
            rows.append(("reach", "REACHABLE", int(self.reachable.sum())))
        df = pd.DataFrame(rows, columns=["group", "name", "cells"])
        df.insert(0, "vehicle", self.vehicle.label)
        df["area_m2"] = df["cells"] * area
        df["share"] = df["cells"] / g.cells
        return df

    def metadata(self) -> dict[str, Any]:
        """Grid, vehicle, options, provenance, units and the reachability start: what every
        file of the map carries."""
        return {
            "grid": self.grid.as_dict(),
            "vehicle": self.vehicle.as_dict(),
            **self.provenance,
            "units": {k: LAYER_UNITS[k] for k in self.layers()},
            "coordinates": "world [m]; x right, z down the page (true top view, Y up)",
            "reach_start": self.reach_start,
        }

    def reach(
        self, start: tuple[float, float], heading_deg: float = 0.0, *, device: str | None = None
    ) -> np.ndarray:
        """The cells this vehicle can reach from world point ``start`` (x, z) [m] facing
        ``heading_deg``, by legal moves (:func:`reach_states`); sets and returns
        :attr:`reachable` ((nz, nx) bool). The start is the cell holding ``start``, in the
        computed heading nearest ``heading_deg``; if that pose is illegal nothing is reachable
        (a warning says so)."""
        x, z = (float(v) for v in start)
        if not (math.isfinite(x) and math.isfinite(z) and math.isfinite(float(heading_deg))):
            raise ValueError(f"start and heading must be finite, got {start}, {heading_deg}")
        r, q = self.grid.cell_of(x, z)
        h = self.grid.heading_index(float(heading_deg))
        if not (int(self.heading_mask[r, q]) >> h) & 1:
            warnings.warn(
                f"the start pose ({x:g}, {z:g}) heading {self.grid.headings_deg[h]:g} deg is "
                f"illegal for {self.vehicle.label} ({Status(int(self.cause[r, q])).name} in "
                "most headings there): nothing is reachable",
                stacklevel=2,
            )
        states = reach_states(
            self.heading_mask, (r, q), h, headings=self.grid.headings, device=device
        )
        self.reachable = states != 0
        self.reach_start = {"x": x, "z": z, "heading_deg": float(heading_deg), "row": r,
                            "column": q, "heading_index": h}  # fmt: skip
        return self.reachable


def mobility_map(
    scene: Scene,
    vehicle: Vehicle | dict | list,
    cell: float | None = None,
    headings: int = 16,
    region: tuple[float, float, float, float] | None = None,
    device: str | None = None,
    *,
    samples: int = 16,
    tol: float = 1e-4,
    hull_check: bool = False,
    hull_grid: int = 4,
    chunk_size: int | None = None,
    workers: int | None = None,
    progress: bool | Any = False,
    options: TableOptions | None = None,
    y_ref: float | None = None,
) -> MobilityMap | list[MobilityMap]:
    """The mobility map of ``vehicle`` (or one map per vehicle of a list) over ``region``.

    Every lattice point of the region, ``cell`` metres apart, in each of ``headings`` evenly
    spaced headings, is one evaluation of the tables (SPEC §1-§9) through
    :func:`warp_terrain.evaluate_device`, all batched on the device: the fleet is built there
    by a kernel, ``chunk_size`` evaluations a launch, and reduced there to the layers of
    :class:`MobilityMap`; only the layers come back to the host.

    Args:
        scene: the terrain (:class:`Scene`).
        vehicle: a :class:`Vehicle`, a dict of its fields (``length, width, clearance``
            [m], optional ``max_pitch_deg, max_roll_deg`` [deg], ``name``), or a list of
            them (one map each, returned as a list).
        cell: lattice spacing [m], > 0 (default: the DEM's pixel on a georeferenced scene,
            else 1 m).
        headings: H, headings ``h * 360 / H`` [deg] per cell, 1..64.
        region: ``(x0, z0, x1, z1)`` world rectangle [m] (default: the whole scene); see
            :func:`map_grid` for how it becomes a lattice.
        device: ``"cpu"``, ``"cuda:N"`` or ``None`` (CUDA if present, else CPU).
        samples, tol, hull_check, hull_grid: the table options of :func:`warp_terrain.evaluate`.
        chunk_size: evaluations per launch (default 1 M on the CPU, 16 M on CUDA; rounded
            down to whole cells).
        workers: CPU threads (default: every core); results never depend on it.
        progress: ``True`` for a progress bar (on a terminal), or a callable given the
            evaluations done so far.
        options: ``samples, tol, hull_check, hull_grid`` as one
            :class:`~warp_terrain.options.TableOptions` (then leave those keywords unset).
        y_ref: the level mapped [m, world] (SPEC §13): every pose reads the highest
            upward-facing surface at or below ``y_ref + reach`` (a culvert's floor below its
            roof, a bridge's river bed below its deck); ``None`` (default): the vehicle's own
            ``y_ref``, which by default is off: the top surface.

    Returns:
        A :class:`MobilityMap`, or a list of them for a list of vehicles.
    """
    t_start = time.perf_counter()
    check_scene(scene)
    many = isinstance(vehicle, (list, tuple))
    vehicles = [Vehicle.from_any(v) for v in (vehicle if many else [vehicle])]
    if y_ref is not None:  # the map's level (SPEC §13), checked by the record's rule
        vehicles = [dataclasses.replace(v, y_ref=y_ref) for v in vehicles]
    if not vehicles:
        raise ValueError("vehicle list is empty: give at least one vehicle")
    grid = map_grid(scene, cell, headings, region)
    keywords = dict(samples=samples, tol=tol, hull_check=hull_check, hull_grid=hull_grid)
    table = resolve_options(TableOptions, options, keywords)
    dev = resolve_device(device)
    chunk = check_chunk_size(chunk_size) or DEFAULT_CHUNK["cuda" if dev.is_cuda else "cpu"]
    n_workers = check_workers(workers) if dev.is_cpu else 1
    # the lattice fleet is built cell by cell: Morton sorting it would not pay
    evaluator_options = EvaluateOptions(**table.table_dict(), sort=False)
    maps = []
    for v in vehicles:
        t0 = time.perf_counter()
        m = _map_one(scene, v, grid, dev, evaluator_options, chunk, n_workers, progress)
        m.seconds["total"] = time.perf_counter() - (t0 if maps else t_start)
        maps.append(m)
    return maps if many else maps[0]


def dem_pixels(scene: Scene) -> tuple[float, float, float, int, int] | None:
    """``(west, north, pixel, nx, nz)`` of a georeferenced scene's height grid: world x of
    its west edge, world z (= -northing) of its north edge, pixel size [m] and pixel counts;
    ``None`` for a scene without one (no CRS transform or no height grid)."""
    if scene.transform is None or scene.heightfield is None:
        return None
    a, _, c, _, e, f = scene.transform
    unit = scene.crs_unit_m
    nz, nx = scene.heightfield[0].shape
    return c * unit, -f * unit, a * unit, nx, nz


def map_grid(
    scene: Scene,
    cell: float | None,
    headings: int,
    region: tuple[float, float, float, float] | None,
) -> Grid:
    """The :class:`Grid` of a map; ValueError/TypeError naming a bad ``cell``, ``headings``
    or ``region``.

    On a georeferenced scene (:func:`dem_pixels`) the lattice starts at the DEM's north-west
    corner and steps by ``cell`` (default: the pixel, so one cell per pixel centred on its
    sample): a region, inside the DEM's extent (pixel edges), snaps outward to the lattice's
    cell edges, and cells that would reach past the DEM's east or south edge are left out. So
    a ``cell`` of k pixels has its edges on every k-th pixel edge. Elsewhere (default cell
    1 m) the lattice starts at the region's corner (default: ``scene.bounds``) and holds
    ``floor((x1 - x0) / cell)`` columns and ``floor((z1 - z0) / cell)`` rows (a remainder
    narrower than a cell at the far edges is left out).
    """
    pixels = dem_pixels(scene)
    if cell is None:
        cell = 1.0 if pixels is None else pixels[2]
    cell, headings = check_lattice(cell, headings)
    if pixels is None:
        (sx0, sz0), (sx1, sz1) = scene.bounds
    else:
        west, north, pixel, pnx, pnz = pixels
        sx0, sz0, sx1, sz1 = west, north, west + pnx * pixel, north + pnz * pixel
    if region is None:
        x0, z0, x1, z1 = float(sx0), float(sz0), float(sx1), float(sz1)
    else:
        x0, z0, x1, z1 = _check_region(region, scene.name, (sx0, sz0, sx1, sz1))
    if pixels is None:
        nx = int(math.floor((x1 - x0) / cell + 1e-9))
        nz = int(math.floor((z1 - z0) / cell + 1e-9))
    else:
        (x0, nx), (z0, nz) = (
            _snap(lo, hi, start, end, cell) for lo, hi, start, end in
            ((x0, x1, sx0, sx1), (z0, z1, sz0, sz1))
        )  # fmt: skip
    if nx < 1 or nz < 1:
        raise ValueError(
            f"the region is {x1 - x0:g} x {z1 - z0:g} m, narrower than one cell of {cell:g} m: "
            "give a smaller cell or a larger region"
        )
    if nx * nz > MAX_CELLS:
        raise ValueError(
            f"a map of {nz:,} x {nx:,} cells is larger than {MAX_CELLS:,} cells: give a larger "
            "cell or a smaller region"
        )
    return Grid(x0=x0, z0=z0, cell=cell, nx=nx, nz=nz, headings=headings)


def _check_region(region: Any, name: str, bounds: tuple[float, ...]) -> tuple[float, ...]:
    """``region`` as four floats inside ``bounds`` (x0, z0, x1, z1), else TypeError/ValueError."""
    sx0, sz0, sx1, sz1 = bounds
    try:
        x0, z0, x1, z1 = (float(v) for v in region)
    except (TypeError, ValueError):
        raise TypeError(
            f"region must be four numbers (x0, z0, x1, z1) [m], got {shown(region)}"
        ) from None
    if not all(math.isfinite(v) for v in (x0, z0, x1, z1)):
        raise ValueError(f"region must be finite, got {shown(region)}")
    if not (x1 > x0 and z1 > z0):
        raise ValueError(f"region (x0, z0, x1, z1) needs x1 > x0 and z1 > z0, got {shown(region)}")
    slack = 1e-6 * max(1.0, abs(sx0), abs(sx1), abs(sz0), abs(sz1))
    if x0 < sx0 - slack or z0 < sz0 - slack or x1 > sx1 + slack or z1 > sz1 + slack:
        raise ValueError(
            f"region {shown(tuple(region))} is not inside the scene {name!r}'s bounds "
            f"x [{sx0:g}, {sx1:g}], z [{sz0:g}, {sz1:g}] m"
        )
    return x0, z0, x1, z1


def _snap(lo: float, hi: float, start: float, end: float, cell: float) -> tuple[float, int]:
    """``(first cell's edge, cells)`` of the lattice ``start + i cell`` covering [lo, hi]
    (outward to cell edges, a hair of float noise forgiven), cells past ``end`` left out."""
    eps = 1e-6
    last = math.floor((end - start) / cell + eps)
    i0 = max(0, math.floor((lo - start) / cell + eps))
    i1 = min(last, math.ceil((hi - start) / cell - eps))
    return start + i0 * cell, i1 - i0


def check_lattice(cell: Any, headings: Any) -> tuple[float | None, int]:
    """``(cell, headings)`` checked: a finite number > 0 m (or ``None``: the default) and an
    integer in [1, 64] (TypeError for a wrong type, ValueError naming the bound)."""
    if cell is None:
        return None, check_lattice(1.0, headings)[1]
    if isinstance(cell, (bool, np.bool_)) or not isinstance(cell, (int, float, np.number)):
        raise TypeError(f"cell must be a number of metres, got {shown(cell)}")
    cell = float(cell)
    if not (math.isfinite(cell) and cell > 0):
        raise ValueError(f"cell must be a finite number > 0 m, got {shown(cell)}")
    if isinstance(headings, (int, np.integer)) and not isinstance(headings, bool):
        if headings > MAX_HEADINGS:
            raise ValueError(
                f"headings must be in [1, {MAX_HEADINGS}] (the heading mask is one uint64 a "
                f"cell), got {headings}"
            )
    return cell, int_option("headings", headings, 1, MAX_HEADINGS)


def _map_one(
    scene, vehicle, grid, dev, options: EvaluateOptions, chunk, n_workers, progress
) -> MobilityMap:
    """One vehicle's map on device ``dev`` with the evaluator's ``options`` (see
    :func:`mobility_map`)."""
    H, n_cells = grid.headings, grid.cells
    cells_per_chunk = max(1, chunk // H)
    size = min(cells_per_chunk, n_cells) * H
    origin = scene.local_origin  # the lattice's axes world -> local at the loop's edge
    xs = wp.array(to_kernel("cx", grid.xs, origin), dtype=float, device=dev)
    zs = wp.array(to_kernel("cz", grid.zs, origin), dtype=float, device=dev)
    hdeg = wp.array(grid.headings_deg.astype(np.float32), dtype=float, device=dev)
    fleet_cols = {k_: wp.empty(size, dtype=float, device=dev) for k_ in ("cx", "cz", "heading_deg")}
    out = DeviceResult.allocate(size, dev)
    layers = {
        "legal_count": wp.empty(n_cells, dtype=int, device=dev),
        "heading_mask": wp.empty(n_cells, dtype=wp.uint64, device=dev),
        "max_abs_pitch_deg": wp.empty(n_cells, dtype=float, device=dev),
        "max_abs_roll_deg": wp.empty(n_cells, dtype=float, device=dev),
        "cause": wp.empty(n_cells, dtype=int, device=dev),
        "feature": wp.empty(n_cells, dtype=int, device=dev),
    }
    shared = {f.name: getattr(vehicle, f.name) for f in VEHICLE_FIELDS}  # the record's fields
    for k in HEIGHT_FIELDS:  # world heights (y_ref) -> local, as the lattice's centres are
        shared[k] = float(to_kernel(k, np.float64(shared[k]), origin))

    def run(piece: tuple[int, int, int]) -> None:
        """Cells [c0, c1) of the map into rows from ``offset`` of the chunk buffers."""
        c0, c1, offset = piece
        a, b = offset * H, (offset + c1 - c0) * H
        cols = {k_: v[a:b] for k_, v in fleet_cols.items()}
        wp.launch(
            mobility_kernels.lattice_fleet_kernel, dim=b - a,
            inputs=[c0, grid.nx, H, xs, zs, hdeg], outputs=[cols["cx"], cols["cz"],
                                                            cols["heading_deg"]],
            device=dev,
        )  # fmt: skip
        res = evaluate_device(scene, {**cols, **shared}, out=out.view(a, b), options=options)
        wp.launch(
            mobility_kernels.cell_layers_kernel, dim=c1 - c0,
            inputs=[c0, H, res.status, res.pitch, res.roll, res.feature],
            outputs=list(layers.values()), device=dev,
        )  # fmt: skip
        report((c1 - c0) * H)

    executor = Executor(n_workers, what="piece of cells")
    with reporting(progress, n_cells * H, unit="cell-heading", desc="map") as report:
        wp.synchronize_device(dev)
        t0 = time.perf_counter()
        for first in range(0, n_cells, cells_per_chunk):
            last = min(first + cells_per_chunk, n_cells)
            pieces = [(first, last, 0)]
            if n_workers > 1:
                if first == 0:  # load the kernel modules once before threads launch them
                    run((0, 1, 0))
                    first = 1
                per = max(1, MIN_PIECE // H, -(-(last - first) // (4 * n_workers)))
                pieces = [(c, min(c + per, last), c - first) for c in range(first, last, per)]
            executor.run(run, pieces)
        wp.synchronize_device(dev)
        evaluate_s = time.perf_counter() - t0
    shape = (grid.nz, grid.nx)
    host = {k_: v.numpy().reshape(shape) for k_, v in layers.items()}
    count = host["legal_count"].astype(np.int32)
    table = options.table_dict()
    prov = provenance(scene, dev.alias, {**table, "cell": grid.cell, "headings": H})
    return MobilityMap(
        vehicle=vehicle,
        grid=grid,
        legal_fraction=(count / np.float32(H)).astype(np.float32),
        legal_count=count,
        heading_mask=host["heading_mask"].astype(np.uint64),
        max_abs_pitch_deg=host["max_abs_pitch_deg"].astype(np.float32),
        max_abs_roll_deg=host["max_abs_roll_deg"].astype(np.float32),
        cause=host["cause"].astype(np.int8),
        feature=host["feature"].astype(np.int32),
        provenance=prov,
        seconds={"evaluate": evaluate_s},
    )


def move_headings(headings: int) -> np.ndarray:
    """(8,) int: for each move of :data:`MOVES`, the computed heading nearest its direction
    (the heading a vehicle drives that move in)."""
    step = 360.0 / headings
    return np.array([int(math.floor(45.0 * k / step + 0.5)) % headings for k in range(8)])


def reach_states(
    legal_mask: np.ndarray,
    start: tuple[int, int],
    start_heading: int,
    *,
    headings: int,
    device: str | None = None,
) -> np.ndarray:
    """Reachable (cell, heading) states by legal moves, as heading bit masks, on the device.

    The vehicle's state is a cell and one of the H computed headings. From state (c, h) it
    may (a) pivot-turn in place to (c, h +- 1) and (b) drive to the neighbouring cell in
    direction k of the 8 :data:`MOVES` when h is the heading nearest that direction
    (:func:`move_headings`; with H = 8 or a multiple of 8, exactly the move's direction);
    a move is legal when the pose on arrival is legal (its bit set in ``legal_mask``), so a
    turn passes only through legal headings and a drive arrives in its heading of travel.
    Iterative relaxation (kernels/mobility.py ``reach_kernel``) until nothing changes.

    Args:
        legal_mask: (nz, nx) uint64 heading masks (:attr:`MobilityMap.heading_mask`).
        start: ``(r, q)`` start cell. start_heading: start heading index.
        headings: H, the computed headings (``grid.headings``).
        device: where the relaxation runs.

    Returns:
        (nz, nx) uint64: bit h of cell (r, q) set when state ((r, q), h) is reachable (all
        zero when the start pose is illegal).
    """
    mask = np.ascontiguousarray(legal_mask, np.uint64)
    if mask.ndim != 2:
        raise ValueError(f"legal_mask must be (nz, nx), got shape {mask.shape}")
    if not 1 <= headings <= MAX_HEADINGS:
        raise ValueError(f"headings must be in [1, {MAX_HEADINGS}], got {headings}")
    nz, nx = mask.shape
    r, q = start
    if not (0 <= r < nz and 0 <= q < nx and 0 <= start_heading < headings):
        raise ValueError(f"start {start} heading {start_heading} outside ({nz}, {nx}) x {headings}")
    dev = resolve_device(device)
    full = np.uint64(2**64 - 1) if headings == 64 else np.uint64((1 << headings) - 1)
    init = np.zeros(mask.shape, np.uint64)
    init[r, q] = mask[r, q] & np.uint64(1 << start_heading)
    if init[r, q] == 0:  # an illegal start reaches nothing
        return init
    reached = wp.array(init.ravel(), dtype=wp.uint64, device=dev)
    legal = wp.array(mask.ravel(), dtype=wp.uint64, device=dev)
    bits = [np.uint64(1 << int(h)) for h in move_headings(headings)]
    move_dx = wp.array([m[0] for m in MOVES], dtype=int, device=dev)
    move_dz = wp.array([m[1] for m in MOVES], dtype=int, device=dev)
    move_bit = wp.array(np.array(bits, np.uint64), dtype=wp.uint64, device=dev)
    changed = wp.zeros(1, dtype=int, device=dev)
    sweeps, limit = 0, nx * nz * headings + SWEEPS_PER_CHECK
    while True:
        changed.zero_()
        for _ in range(SWEEPS_PER_CHECK):
            wp.launch(
                mobility_kernels.reach_kernel, dim=nx * nz,
                inputs=[nx, nz, headings, wp.uint64(full), sweeps % 2, move_dx, move_dz,
                        move_bit, legal],
                outputs=[reached, changed], device=dev,
            )  # fmt: skip
            sweeps += 1
        if changed.numpy()[0] == 0:
            break
        if sweeps > limit:  # cannot happen: every productive sweep sets a new bit
            raise RuntimeError(f"reachability did not converge in {sweeps} sweeps")
    return reached.numpy().reshape(nz, nx)


def metadata_json(meta: dict[str, Any]) -> str:
    """``meta`` as JSON (NumPy numbers as Python ones, inf/NaN as null)."""
    return json.dumps(_json_safe(meta), allow_nan=False)


#: Each layer's band in a georeferenced map raster: (NumPy dtype, nodata or None). The nodata
#: value marks a cell where the layer has no value: no legal heading (max |pitch|, |roll|),
#: no feature, no illegal heading (``cause`` OK).
LAYER_BANDS: dict[str, tuple[str, float | int | None]] = {
    "legal_fraction": ("float32", None),
    "legal_count": ("uint8", None),
    "heading_mask": ("uint32", None),  # narrowed to the headings by raster_bands
    "max_abs_pitch_deg": ("float32", math.nan),
    "max_abs_roll_deg": ("float32", math.nan),
    "cause": ("uint8", int(Status.OK)),
    "feature": ("int32", -1),
    "map_class": ("uint8", None),
    "reachable": ("uint8", None),
}
#: GDAL's names of the band dtypes (VRT ``dataType``).
GDAL_TYPES = {"uint8": "Byte", "uint16": "UInt16", "uint32": "UInt32", "int32": "Int32",
              "float32": "Float32"}  # fmt: skip


@dataclass(frozen=True)
class Band:
    """One band of a map raster: ``name`` (the layer, or ``heading_mask_bits_0_31`` /
    ``_32_63`` of a mask of more than 32 headings), ``data`` (nz, nx) in its ``dtype``,
    ``nodata`` (None: every cell has a value) and GDAL ``unit``."""

    name: str
    data: np.ndarray
    nodata: float | int | None
    unit: str

    @property
    def dtype(self) -> str:
        return str(self.data.dtype)


def raster_bands(m: MobilityMap) -> list[Band]:
    """The layers as raster bands, each in the smallest dtype that holds it exactly
    (:data:`LAYER_BANDS`; the heading mask in uint8/16/32 by the headings, or its low and high
    32 bits as two uint32 bands beyond 32)."""
    bands = []
    for name, a in m.layers().items():
        dtype, nodata = LAYER_BANDS[name]
        unit = LAYER_UNITS[name]
        if name == "heading_mask":
            h = m.grid.headings
            if h > 32:
                low = a & np.uint64(0xFFFFFFFF)
                bands.append(Band("heading_mask_bits_0_31", low.astype(np.uint32), None, unit))
                high = (a >> np.uint64(32)).astype(np.uint32)
                bands.append(Band("heading_mask_bits_32_63", high, None, unit))
                continue
            dtype = "uint8" if h <= 8 else "uint16" if h <= 16 else "uint32"
        bands.append(Band(name, a.astype(dtype), nodata, unit))
    return bands


def map_transform(grid: Grid, scene: Scene | None):
    """The north-up ``rasterio.Affine`` of a map's raster in its scene's CRS units: on a
    georeferenced scene, computed from the DEM's own transform (the default grid gets it
    unchanged; a cell of k pixels, its pixel size times k), else from the grid in metres."""
    from rasterio.transform import Affine

    g = grid
    pixels = None if scene is None else dem_pixels(scene)
    if pixels is None:
        return Affine(g.cell, 0.0, g.x0, 0.0, -g.cell, -g.z0)  # north-up: northing = -z
    a, _, c, _, e, f = scene.transform
    west, north, pixel, _, _ = pixels
    k = g.cell / pixel
    k = round(k) if abs(k - round(k)) <= 1e-9 * k else k  # whole pixels: exact products
    q0 = round((g.x0 - west) / g.cell) * k
    r0 = round((g.z0 - north) / g.cell) * k
    return Affine(a * k, 0.0, c + q0 * a, 0.0, e * k, f + r0 * e)


def write_raster(m: MobilityMap, path: str | os.PathLike, scene: Scene | None = None) -> str:
    """Write every layer of ``m`` with its grid and :meth:`MobilityMap.metadata`.

    When ``scene`` carries a georeference (a DEM scene) and rasterio is installed (or
    ``path`` ends in ``.vrt``): one single-band GeoTIFF per band of :func:`raster_bands`
    (``<stem>.<band>.tif``: its own dtype, nodata, GDAL unit and description, deflate, the
    scene's CRS, north-up on :func:`map_transform`: the DEM's pixel grid) and ``<stem>.vrt``
    stacking them (GDAL's VRT: one file of every band, each in its dtype, that rasterio,
    GDAL and QGIS open). A GeoTIFF holds one dtype for all its bands, hence one per band.
    Otherwise NumPy ``.npz`` (each layer in its own dtype, ``metadata`` a JSON string).
    ``path`` without a suffix gets ``.vrt`` or ``.npz``. Returns the path written (each file
    atomically)."""
    path = os.fspath(path)
    stem, suffix = os.path.splitext(path)
    if suffix.lower() in (".tif", ".tiff"):
        raise ValueError(
            f"{path!r}: a map's layers have dtypes of their own and a GeoTIFF holds one dtype "
            f"for all its bands: give {stem + '.vrt'!r} (a VRT of one GeoTIFF per layer) or a "
            "path without a suffix"
        )
    geo = scene is not None and scene.crs is not None
    if geo:
        try:
            import rasterio  # noqa: F401
        except ImportError:
            geo = False
    if not suffix:
        suffix = ".vrt" if geo else ".npz"
        path += suffix
    meta = metadata_json(m.metadata())
    if suffix.lower() == ".vrt":
        _write_geotiffs(m, stem, scene, meta)
        return path
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        np.savez_compressed(f, **m.layers(), metadata=np.array(meta))
    return path


def _write_geotiffs(m: MobilityMap, stem: str, scene: Scene | None, meta: str) -> None:
    """``<stem>.<band>.tif`` for every band and ``<stem>.vrt`` over them (see write_raster)."""
    import xml.etree.ElementTree as ET

    import rasterio

    g = m.grid
    crs = None if scene is None else scene.crs
    transform = map_transform(g, scene)
    vrt = ET.Element("VRTDataset", rasterXSize=str(g.nx), rasterYSize=str(g.nz))
    if crs is not None:
        ET.SubElement(vrt, "SRS").text = rasterio.crs.CRS.from_user_input(crs).to_wkt()
    ET.SubElement(vrt, "GeoTransform").text = ", ".join(repr(v) for v in transform.to_gdal())
    md = ET.SubElement(vrt, "Metadata")
    ET.SubElement(md, "MDI", key="warp_terrain").text = meta
    for i, b in enumerate(raster_bands(m), start=1):
        tif = f"{stem}.{b.name}.tif"
        profile = dict(
            driver="GTiff", height=g.nz, width=g.nx, count=1, dtype=b.dtype, crs=crs,
            transform=transform, nodata=b.nodata, compress="deflate",
        )  # fmt: skip
        with atomic_path(tif) as tmp, rasterio.open(tmp, "w", **profile) as dst:
            dst.write(b.data, 1)
            dst.set_band_description(1, b.name)
            dst.set_band_unit(1, b.unit)
            dst.update_tags(warp_terrain=meta)
        band = ET.SubElement(vrt, "VRTRasterBand", dataType=GDAL_TYPES[b.dtype], band=str(i))
        ET.SubElement(band, "Description").text = b.name
        if b.nodata is not None:
            ET.SubElement(band, "NoDataValue").text = repr(float(b.nodata))
        ET.SubElement(band, "UnitType").text = b.unit
        source = ET.SubElement(band, "SimpleSource")
        ET.SubElement(source, "SourceFilename", relativeToVRT="1").text = os.path.basename(tif)
        ET.SubElement(source, "SourceBand").text = "1"
    ET.indent(vrt)
    with atomic_path(stem + ".vrt") as tmp:
        ET.ElementTree(vrt).write(tmp, encoding="utf-8", xml_declaration=False)


def write_summary(maps: list[MobilityMap], path: str | os.PathLike) -> str:
    """The :meth:`MobilityMap.summary` rows of every map in one table: Parquet (units as field
    metadata, provenance and each map's grid and vehicle as ``warp_terrain.*`` schema
    metadata) or CSV by suffix; written atomically. Returns the path."""
    import pandas as pd

    path = os.fspath(path)
    df = pd.concat([m.summary() for m in maps], ignore_index=True)
    with atomic_path(path) as tmp:
        if path.endswith(".csv"):
            df.to_csv(tmp, index=False)
        else:
            meta = {**maps[0].provenance,
                    "maps": [{k: v for k, v in m.metadata().items() if k in
                              ("grid", "vehicle", "reach_start")} for m in maps]}  # fmt: skip
            write_parquet(df, tmp, {"area_m2": "m2", "share": "1"}, meta)
    return path
