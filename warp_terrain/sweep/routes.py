"""Routes of a sweep (SPEC §10): starts, vehicles and steering as a struct of arrays."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..checks import BYTES_PER_ROUTE, check_memory, shown
from ..fleet import FIELD_RULES, check_field, numeric_field, resolve_azimuth
from ..options import MAX_ROUTES, bool_option, int_option, seed_value
from ..scene import Scene
from ..vehicle import DEFAULT_TANK, FIELDS, NAN, OFF, POSE_FIELDS, with_defaults

#: Steering fields of :class:`Routes` (the route's, not the vehicle's).
STEERING_FIELDS = ("heading_noise_deg", "block_turn_deg", "waypoint_radius")
#: Float fields of :class:`Routes`, each (R,) or (1,) float32: the start pose, the speed, the
#: vehicle's fields (the table, ``vehicle.py``), the steering.
ROUTE_FIELDS = (*POSE_FIELDS, "speed", *FIELDS, *STEERING_FIELDS)

MAX_ROUTE_ID = 2**31 - 1


@dataclass(frozen=True)
class Routes:
    """R routes as a struct of arrays; a field of length 1 is shared by all routes.

    Attributes:
        cx, cz: start centre [m], world coordinates, float64.
        heading_deg: start heading ψ [deg], from +X toward +Z (default 0). ``azimuth_deg=``
            gives it as an azimuth instead [deg, clockwise from north]: ``heading_deg =
            azimuth_deg - 90`` (:mod:`warp_terrain.gis`); both given is an error.
        speed: v [m/s], >= 0; each step moves v·dt.
        length, width: hull sizes [m], > 0. clearance: belly height [m], >= 0.
        max_pitch_deg, max_roll_deg: SPEC §9 limits [deg]; inf = off (``None`` is read as off).
        override_diameter: trees of stem diameter <= this are pushed over [m], >= 0 (SPEC §12).
        y_ref: the start's level [m, world] (SPEC §13); NaN = off: the first step's rays from
            the top; on a scene with levels each later step reads the last accepted ``y``.
        reach: [m], > 0; NaN = ``length / 2``.
        hull_height: hull height above the contact plane [m], > 0 (SPEC §13 ``HEADROOM``);
            NaN = off.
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
    override_diameter: np.ndarray
    y_ref: np.ndarray
    reach: np.ndarray
    hull_height: np.ndarray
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
        heading_deg: Any = None,
        speed: Any = 5.0,
        length: Any = DEFAULT_TANK["length"],
        width: Any = DEFAULT_TANK["width"],
        clearance: Any = DEFAULT_TANK["clearance"],
        *,
        max_pitch_deg: Any = OFF,
        max_roll_deg: Any = OFF,
        override_diameter: Any = 0.0,
        y_ref: Any = NAN,
        reach: Any = NAN,
        hull_height: Any = NAN,
        heading_noise_deg: Any = 0.0,
        block_turn_deg: Any = 0.0,
        waypoints: Any = None,
        waypoint_count: Any = None,
        waypoint_radius: Any = 5.0,
        route_id: Any = None,
        azimuth_deg: Any = None,
    ) -> None:
        given = locals()  # the float fields by name (the vehicle's: the table's, vehicle.py)
        values = with_defaults({k: given[k] for k in ROUTE_FIELDS})
        if heading_deg is None and azimuth_deg is None:
            values["heading_deg"] = 0.0
        values["azimuth_deg"] = azimuth_deg
        arrays = {k: _float_field(k, v) for k, v in resolve_azimuth(values, "routes").items()}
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
        for name, (holds, what) in FIELD_RULES.items():  # the vehicle's (the table)
            _check(name, arrays[name], holds(arrays[name]), what)
        for name in ("speed", "heading_noise_deg"):
            _check(name, arrays[name], arrays[name] >= 0, "must be >= 0")
        _check("waypoint_radius", arrays["waypoint_radius"], arrays["waypoint_radius"] > 0,
               "must be > 0 m")  # fmt: skip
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
        length: float = DEFAULT_TANK["length"],
        width: float = DEFAULT_TANK["width"],
        clearance: float = DEFAULT_TANK["clearance"],
        heading_noise_deg: float = 2.0,
        block_turn_deg: float = 45.0,
        max_pitch_deg: float = OFF,
        max_roll_deg: float = OFF,
        override_diameter: float = 0.0,
        apart: bool = False,
        y_ref: float = NAN,
        reach: float = NAN,
        hull_height: float = NAN,
    ) -> Routes:
        """``n`` routes with starts uniform in the scene bounds shrunk by ``margin`` [m] and
        headings uniform in [0, 360), drawn with ``numpy.random.default_rng(seed)``.

        ``apart=True`` (for ``sweep(..., interact=True)``, which refuses overlapping starts):
        the starts are the centres of ``n`` distinct random cells of a lattice over that area
        whose side is the footprint's diagonal, so no two footprints overlap (ValueError when
        fewer than ``n`` cells fit)."""
        n = int_option("n", n, 1, MAX_ROUTES)
        check_memory(f"{n:,} routes", n * BYTES_PER_ROUTE, "sweep fewer routes")
        if not (isinstance(margin, (int, float)) and math.isfinite(margin) and margin >= 0):
            raise ValueError(f"margin must be a finite number >= 0 m, got {shown(margin)}")
        (x0, z0), (x1, z1) = scene.bounds
        if x1 - x0 <= 2 * margin or z1 - z0 <= 2 * margin:
            raise ValueError(
                f"margin={margin} m leaves no room in the scene bounds "
                f"x [{x0:g}, {x1:g}] z [{z0:g}, {z1:g}] m"
            )
        given = locals()  # the vehicle's fields by the table's names (vehicle.py)
        rng = np.random.default_rng(seed_value(seed))
        lo, hi = (x0 + margin, z0 + margin), (x1 - margin, z1 - margin)
        if bool_option("apart", apart):
            cx, cz = _apart_starts(rng, n, lo, hi, math.hypot(length, width) * APART_SLACK)
        else:
            cx, cz = rng.uniform(lo[0], hi[0], n), rng.uniform(lo[1], hi[1], n)
        return cls(
            cx=cx,
            cz=cz,
            heading_deg=rng.uniform(0.0, 360.0, n),
            speed=speed,
            heading_noise_deg=heading_noise_deg,
            block_turn_deg=block_turn_deg,
            **{k: given[k] for k in FIELDS},
        )

    def field(self, name: str) -> np.ndarray:
        """Field ``name`` broadcast to (R,)."""
        return np.broadcast_to(getattr(self, name), (len(self),))


#: ``Routes.random(apart=True)``'s lattice side over the footprint's diagonal (a margin over
#: float32 rounding and ``tol``).
APART_SLACK = 1.01


def _apart_starts(rng, n: int, lo: tuple, hi: tuple, side: float) -> tuple:
    """Centres (x, z) [m] of ``n`` distinct random cells of side ``side`` [m] in the box
    ``lo``..``hi``."""
    nx, nz = int((hi[0] - lo[0]) // side), int((hi[1] - lo[1]) // side)
    if n > nx * nz:
        raise ValueError(
            f"apart=True: at most {nx * nz:,} routes fit apart (cells of {side:.2f} m in "
            f"x [{lo[0]:g}, {hi[0]:g}] z [{lo[1]:g}, {hi[1]:g}] m), asked for {n:,}; sweep "
            "fewer routes, smaller vehicles or a smaller margin"
        )
    cells = rng.choice(nx * nz, n, replace=False)
    return lo[0] + side * (cells % nx + 0.5), lo[1] + side * (cells // nx + 0.5)


def _float_field(name: str, value: Any) -> np.ndarray:
    return numeric_field(name, value, owner="route")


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
