"""The evaluator: one scene on one device, its buffers reused; host batches cut into chunks
(bounded memory), host<->device transfers, and CPU threads over input ranges or spatial tiles
(every loop over pieces run by :class:`~warp_terrain.executor.Executor`).
The kernels it launches over each batch are a :class:`~warp_terrain.schedules.Schedule`'s.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Mapping
from typing import Any

import numpy as np
import warp as wp

from .checks import shown
from .conversions import KERNEL_INPUTS, to_host, to_kernel
from .device_scene import DeviceScene, device_scene, resolve_device
from .executor import Executor, shard_bounds, span
from .fleet import Fleet
from .kernels import morton
from .kernels import rows as row_kernels
from .options import EvaluateOptions, check_chunk_size, check_scene, check_workers, resolve_options
from .ordering import SORT_MIN_COUNT, morton_order, sort_pays
from .progress import reporting
from .result import DeviceResult, Result, provenance
from .scene import MAX_LOCAL_COORDINATE, Scene
from .schedules import (
    KERNEL_FLEET_FIELDS,
    Batch,
    Kernels,
    Schedule,
    Scratch,
    default_schedule,
    fleet_arrays,
)
from .tile_copies import TileCopies
from .tiles import Tile, guided_weights, spatial_tiles
from .transfer import HostPipeline, piece_bounds

#: :data:`KERNEL_FLEET_FIELDS` as a set (``check_launch``).
KERNEL_FLEET_SET = frozenset(KERNEL_FLEET_FIELDS)

#: Vehicles per launch. Bounds device memory (about 80 bytes a vehicle in flight); the CUDA
#: host path cuts it further (``transfer.MAX_PIECE``, ``transfer.MIN_PIECES``).
DEFAULT_CHUNK = {"cpu": 1 << 20, "cuda": 1 << 24}

#: Fewest vehicles worth a CPU worker thread of their own.
MIN_SHARD = 4096

#: Spatial tiles per CPU worker, in rounds of halving size (``tiles.guided_weights``): threads
#: take them as they come free, so the small last ones balance the load; 0 cuts by input
#: range instead (what benchmarks/cpu_scaling.py compares against). Four against six on two
#: 16-core hosts: 12.6x / 12.8x and 10.3x / 9.9x (the noise is ~3%); four makes fewer
#: launches and merges, each a few GIL hand-offs (benchmarks/RESULTS.md, fourth session).
TILES_PER_WORKER = 4


class Evaluator:
    """Launches the tables for batches of vehicles on one device; buffers are reused.

    Args:
        scene: the terrain.
        device: Warp device; ``None`` = CUDA if present, else CPU.
        samples: K obstruction samples per corner pair (SPEC §3), 1..4096.
        tol: height tolerance [m] (SPEC §2).
        hull_check: SPEC §9 hull check on a ``hull_grid`` x ``hull_grid`` lattice (1..64).
        sort: process vehicles in Morton order of their centres (``None``: where it pays,
            ``ordering.sort_pays``: large BVH batches, never a heightfield).
        bvh: terrain BVH constructor (see :func:`warp_terrain.device_scene.device_scene`).
        multipass: run the tables as the four passes of kernels/pipeline.py (corner rays four
            threads per vehicle in Morton order; the vehicles no feature governs in input
            order; obstruction samples of the others one thread per ray; then their tables)
            instead of one kernel. ``None``: on CUDA, where it is faster; one kernel on the
            CPU. Results never depend on it (on CUDA: up to float rounding, ~1e-5 m).
        options: all of the above but ``device`` as one
            :class:`~warp_terrain.options.EvaluateOptions` (then leave those keywords unset).
        schedule: the launch schedule (:mod:`warp_terrain.schedules`; e.g.
            ``MultiPass(wait_for_count=False)``, CUDA's, on the CPU); ``None``: by
            ``multipass`` and the device.
    """

    def __init__(
        self,
        scene: Scene,
        *,
        device: str | None = None,
        samples: int = 16,
        tol: float = 1e-4,
        hull_check: bool = False,
        hull_grid: int = 4,
        sort: bool | None = None,
        bvh: str | None = None,
        multipass: bool | None = None,
        options: EvaluateOptions | None = None,
        schedule: Schedule | None = None,
    ) -> None:
        keywords = dict(samples=samples, tol=tol, hull_check=hull_check, hull_grid=hull_grid,
                        sort=sort, bvh=bvh, multipass=multipass)  # fmt: skip
        self.options = resolve_options(EvaluateOptions, options, keywords)
        self.scene = check_scene(scene)
        self.device = resolve_device(device)
        if schedule is None:
            schedule = default_schedule(self.device, self.options.multipass)
        elif not isinstance(schedule, Schedule):
            raise TypeError(
                f"schedule must be a warp_terrain.schedules.Schedule, got {shown(schedule)}"
            )
        elif self.options.multipass not in (None, schedule.multipass):
            raise ValueError(f"multipass={self.options.multipass} contradicts schedule={schedule}")
        self.schedule = schedule
        self.ds: DeviceScene = device_scene(scene, self.device, self.options.bvh)
        self.kernels = Kernels(
            self.ds.terrain, self.options.kernel_struct(), self.options.samples, self.device
        )
        #: CUDA host path: its slots (:class:`~warp_terrain.transfer.HostPipeline`), made
        #: on first use and grown when a call's pieces outgrow them.
        self._pipeline: HostPipeline | None = None
        self._pipeline_lock = threading.Lock()
        #: CUDA host path, the last call: vehicles, bytes copied host->device
        #: (``bytes_in``) and device->host (``bytes_out``), pieces.
        self.last_transfer: dict[str, int] | None = None

    @property
    def multipass(self) -> bool:
        """The multi-pass launch runs (the schedule is a ``MultiPass``)."""
        return self.schedule.multipass

    @property
    def sort(self) -> bool | None:
        return self.options.sort

    def provenance(self) -> dict[str, Any]:
        """Scene, options and device of this evaluator's results (``result.provenance``)."""
        options = dict(self.options.table_dict(as_kernels=True), multipass=self.multipass)
        return provenance(self.scene, self.device.alias, options)

    def launch(
        self,
        fleet: dict[str, wp.array],
        out: DeviceResult,
        previous: wp.array | None = None,
        scratch: Scratch | None = None,
        order: wp.array | None = None,
        *,
        check: bool = True,
    ) -> DeviceResult:
        """Evaluate n vehicles already on the device; no host copies of the fleet or results.

        The multi-pass launch (the CUDA default) reads one int32 back at the end (how many
        vehicles a feature governs: whether the sample buffer was large enough), so it
        waits once for the device's current stream.

        Args:
            fleet: the kernels' fields (``vehicle.KERNEL_FLEET_FIELDS``: the pose, then the
                vehicle's in kernel units, ``max_pitch``/``max_roll`` [rad]) as float32
                arrays of length n or 1.
            out: output arrays of length n.
            previous: optional (n,) vec4 previous heights.
            scratch: working arrays for >= n vehicles (allocated here when not given); one per
                concurrent caller.
            order: optional (m,) int32 input indices: evaluate just these m vehicles, in this
                order (no sort here), writing their rows of ``out``. Concurrent callers may
                share ``fleet`` and ``out`` when their orders are disjoint. Its values are
                not checked (that would read it back): each must be in [0, n).
            check: check the arrays first (:meth:`check_launch`; a few microseconds). Pass
                False only for arrays made to fit, as this class's own host paths do.

        Raises:
            TypeError, ValueError: with ``check``, a missing or unknown fleet field, or an
                array of another length than ``out``'s, dtype or device (nothing is
                launched).
        """
        pending = self.enqueue(fleet, out, previous, scratch, order, check=check)
        if pending is not None:
            pending.finish()
        return out

    def enqueue(
        self,
        fleet: dict[str, wp.array],
        out: DeviceResult,
        previous: wp.array | None = None,
        scratch: Scratch | None = None,
        order: wp.array | None = None,
        *,
        check: bool = True,
    ):
        """:meth:`launch` queued on the device's current stream without its host wait: returns
        the schedule's :class:`~warp_terrain.schedules.Pending` (call its ``finish()`` once
        the stream is done; ``out`` is complete after that) or None (complete when the
        stream is)."""
        if check:
            self.check_launch(fleet, out, previous, order)
        subset = order is not None
        n = order.shape[0] if subset else out.y.shape[0]
        if n == 0:
            return None
        use_sort = sort_pays(
            n, self.sort, self.device, self.ds.mesh is None, not self.schedule.multipass,
            self.ds.objects is not None,
        )  # fmt: skip
        sort_here = not subset and use_sort
        sort_here = sort_here and fleet["cx"].shape[0] == n and fleet["cz"].shape[0] == n
        if (scratch is None or scratch.capacity < n) and (sort_here or self.schedule.needs_scratch):
            scratch = Scratch.allocate(n, self.device)
        if not subset:
            order = self.kernels.empty_int
            if sort_here:
                order = morton_order(
                    fleet["cx"], fleet["cz"], self.scene.local_bounds, (scratch.keys, scratch.order)
                )
        return self.schedule.enqueue(self.kernels, n, self._batch(fleet, out, previous), order,
                                     subset, scratch)  # fmt: skip

    def check_launch(
        self,
        fleet: dict[str, wp.array],
        out: DeviceResult,
        previous: wp.array | None = None,
        order: wp.array | None = None,
    ) -> None:
        """Raise TypeError / ValueError unless :meth:`launch`'s arrays fit together on this
        evaluator's device: ``out`` n long in :attr:`DeviceResult.DTYPES`; every kernel fleet
        field (``KERNEL_FLEET_FIELDS``) a float32 array of length n or 1; ``previous`` (n,)
        vec4; ``order`` 1-D int32 of at most n. A kernel would read or write past the end of
        a shorter array (a crash, or garbage) or leave a longer one's tail unevaluated."""
        dev = self.device
        if not isinstance(out, DeviceResult):
            raise TypeError(f"out must be a warp_terrain.DeviceResult, got {type(out).__name__}")
        if not isinstance(out.y, wp.array):
            raise TypeError(f"out.y must be a wp.array, got {type(out.y).__name__}")
        n = out.y.shape[0]
        if not isinstance(fleet, Mapping):
            raise TypeError(f"fleet must be a dict of wp.arrays, got {type(fleet).__name__}")
        names = set(fleet)
        if names != KERNEL_FLEET_SET:
            raise ValueError(
                f"fleet must have exactly the fields {list(KERNEL_FLEET_FIELDS)} (limits in "
                f"radians); missing {sorted(KERNEL_FLEET_SET - names)}, unknown "
                f"{sorted(names - KERNEL_FLEET_SET)}"
            )
        for k in KERNEL_FLEET_FIELDS:
            a = fleet[k]
            if not (isinstance(a, wp.array) and a.dtype == wp.float32 and a.ndim == 1
                    and a.shape[0] in (1, n) and a.device == dev):  # fmt: skip
                raise ValueError(
                    f"fleet field {k!r} must be a float32 array of length {n} (out's) or 1 on "
                    f"{dev}, got {_describe(a)}"
                )
        out.check(n, dev)
        if previous is not None and not (
            isinstance(previous, wp.array) and previous.dtype == wp.vec4
            and previous.shape == (n,) and previous.device == dev
        ):  # fmt: skip
            raise ValueError(
                f"previous must be a ({n},) vec4 array (out's length) on {dev}, got "
                f"{_describe(previous)}"
            )
        if order is not None and not (
            isinstance(order, wp.array) and order.dtype == wp.int32 and order.ndim == 1
            and order.shape[0] <= n and order.device == dev
        ):  # fmt: skip
            raise ValueError(
                f"order must be a 1-D int32 array of at most {n} (out's length) indices on "
                f"{dev}, got {_describe(order)}"
            )

    def _batch(self, fleet: dict[str, wp.array], out: DeviceResult, previous) -> Batch:
        """The kernels' per-batch arguments (previous heights empty when none)."""
        prev = self.kernels.empty_vec4 if previous is None else previous
        return Batch(fleet_arrays(fleet), prev, out.kernel_outputs(), out.y.shape[0])

    def evaluate(
        self,
        fleet: Fleet | dict | Any,
        *,
        previous: Result | np.ndarray | None = None,
        chunk_size: int | None = None,
        workers: int | None = None,
        progress: bool | Any = False,
    ) -> Result:
        """Host-array entry point: see :func:`warp_terrain.evaluate`."""
        dev = self.device
        chunk = check_chunk_size(chunk_size) or DEFAULT_CHUNK["cuda" if dev.is_cuda else "cpu"]
        n_workers = check_workers(workers)
        fleet = Fleet.from_any(fleet, workers=n_workers)
        n = len(fleet)
        origin = self.scene.local_origin
        prev = previous_heights(previous, n, origin[1])
        if prev is not None:  # world -> local heights (#15), at the loop's edge
            prev = to_kernel("heights", prev, origin)
        result = Result.empty(n)
        result.provenance = self.provenance()
        with reporting(progress, n, unit="vehicle", desc="evaluate") as report:
            if dev.is_cuda:  # heights made world on the way out
                self._run_pipelined(fleet, prev, result, chunk, n_workers, report)
                return result
            if n_workers > 1 and self._tiles_pay(n, n_workers):
                self._run_cpu_tiles(fleet, prev, result, chunk, n_workers, report)
            else:
                self._run_cpu_shards(fleet, prev, result, chunk, n_workers, report)
        return self._heights_to_world(result)

    def _heights_to_world(self, result: Result) -> Result:
        """The kernels' local heights of ``result`` -> world, in place (#15)."""
        for k in ("heights", "y"):
            to_host(k, getattr(result, k), self.scene.local_origin, out=getattr(result, k))
        return result

    # -- host <-> device -----------------------------------------------------------------------

    def _fleet_arrays(self, fleet: Fleet, start: int, stop: int, device) -> dict[str, wp.array]:
        """Arrays of vehicles [start, stop) on ``device`` in the kernels' frame and units
        (:func:`~warp_terrain.conversions.to_kernel`: cx, cz local float32, the limits in
        radians): on the CPU views of the fleet's other float32 columns (no copies),
        elsewhere uploads."""
        origin = self.scene.local_origin
        cols = {k: to_kernel(f, fleet.field(f, start, stop), origin)
                for k, f in KERNEL_INPUTS.items()}  # fmt: skip
        return {k: wp.array(v, dtype=float, device=device, copy=False) for k, v in cols.items()}

    def _previous(self, prev: np.ndarray | None, start: int, stop: int, device):
        return None if prev is None else wp.array(prev[start:stop], dtype=wp.vec4, device=device)

    def _run_pipelined(
        self, fleet: Fleet, prev, result: Result, chunk: int, n_workers: int, report
    ) -> None:
        """The CUDA host path: pieces of at most ``chunk`` vehicles through the slots of
        :mod:`.transfer` (pinned copies on streams overlapping the kernels; ``n_workers``
        host threads fill and empty the pinned buffers), ``result`` left in world heights.
        Sets :attr:`last_transfer`. Runs on the CPU too (tests: no streams, plain buffers)."""
        bounds = piece_bounds(len(fleet), chunk)
        if not bounds:
            return
        size = bounds[0][1] - bounds[0][0]
        with self._pipeline_lock:
            pipe = self._pipeline
            if pipe is None or pipe.capacity < size:
                self._pipeline = None  # the old one's pinned memory goes first
                pipe = self._pipeline = HostPipeline(size, self.device)

        def enqueue(arrays, out, previous, scratch):  # the launch a piece's slot queues
            return self.enqueue(arrays, out, previous, scratch, check=False)

        executor = Executor(n_workers, what="piece of vehicles")
        with pipe.lock:
            copied = pipe.run(enqueue, fleet, prev, result, self.scene.local_origin, bounds,
                              executor, report)  # fmt: skip
        self.last_transfer = {"vehicles": len(fleet), "bytes_in": copied[0],
                              "bytes_out": copied[1], "pieces": len(bounds)}  # fmt: skip

    # -- CPU threads ---------------------------------------------------------------------------

    def _run_cpu_shards(
        self, fleet: Fleet, prev, result: Result, chunk: int, n_workers: int, report
    ) -> None:
        """Shards by input range: at most one per worker and chunk; every vehicle is computed
        on its own, so the split never changes a result (bit for bit). The kernels read the
        fleet and write the result's NumPy memory directly (no copies)."""
        bounds = shard_bounds(len(fleet), chunk, n_workers, min_shard=MIN_SHARD)
        dev = self.device

        def run(b: tuple[int, int]) -> None:
            start, stop = b
            arrays = self._fleet_arrays(fleet, start, stop, dev)
            out = DeviceResult.wrap(result, start, stop, dev)
            self.launch(arrays, out, self._previous(prev, start, stop, dev), check=False)

        executor = Executor(n_workers, what="shard of vehicles")
        if executor.threads(len(bounds)) > 1:
            self._warm_up()
        executor.run(run, bounds, size=span, report=report)

    def _tiles_pay(self, n: int, n_workers: int) -> bool:
        """Cut a CPU batch by space (:mod:`warp_terrain.tiles`) rather than by input range?
        Only when vehicles are Morton-sorted at all and each worker gets a sizeable tile."""
        enough = n >= max(SORT_MIN_COUNT, 2 * MIN_SHARD * n_workers)
        sorted_ = sort_pays(
            n, self.sort, self.device, self.ds.mesh is None, not self.schedule.multipass,
            self.ds.objects is not None,
        )  # fmt: skip
        return TILES_PER_WORKER > 0 and sorted_ and enough

    def _run_cpu_tiles(
        self, fleet: Fleet, prev, result: Result, chunk: int, n_workers: int, report
    ) -> None:
        """CPU threads on spatial tiles of each chunk: ``TILES_PER_WORKER`` tiles a worker of
        halving sizes, taken as threads come free (load balance). A thread copies a tile's
        vehicles into its own contiguous buffers (:class:`~warp_terrain.tile_copies.TileCopies`,
        made once a thread), runs the tables over them in input order and puts the outputs
        back. The cut never changes a result. The multi-pass schedule runs all its passes
        over a tile on the tile's thread."""
        dev = self.device
        n = len(fleet)
        self._warm_up()
        executor = Executor(n_workers, what="spatial tile")
        for start in range(0, n, chunk):
            stop = min(start + chunk, n)
            arrays = self._fleet_arrays(fleet, start, stop, dev)
            out = DeviceResult.wrap(result, start, stop, dev)
            previous = self._previous(prev, start, stop, dev)
            cut = spatial_tiles(
                arrays["cx"], arrays["cz"], self.scene.local_bounds,
                weights=guided_weights(n_workers, TILES_PER_WORKER), runs=n_workers,
                parallel_map=Executor(n_workers, what="sorted run").map,
            )  # fmt: skip
            capacity = max(len(t) for t in cut)

            def copies(arrays=arrays, out=out, previous=previous, capacity=capacity):
                """A thread's buffers and the kernels' arguments over them, made once."""
                c = TileCopies(arrays, out, previous, capacity, dev)
                shared = self.schedule.shared_scratch(capacity, dev)
                scratch = None if shared is None else shared.for_tile()
                return c, self._batch(c.fleet, c.out, c.previous), scratch

            def run(state: tuple, tile: Tile) -> None:
                c, batch, scratch = state
                if len(tile):
                    rows = tile.order(dev)
                    c.take(rows)
                    self.schedule.launch(self.kernels, len(tile), batch, self.kernels.empty_int,
                                         False, scratch)  # fmt: skip
                    c.put(rows)

            executor.run(run, cut, state=copies, size=len, report=report)

    def _warm_up(self) -> None:
        """Load the kernel modules once before threads launch them concurrently."""
        for module in (*self.schedule.modules(), morton, row_kernels):
            wp.load_module(module, device=self.device)


def _describe(a: Any) -> str:
    """``shape (5,) float64 on cpu``, or the type of something that is no ``wp.array``."""
    if not isinstance(a, wp.array):
        return type(a).__name__
    return f"shape {a.shape} {wp.types.type_repr(a.dtype)} on {a.device}"


def previous_heights(previous, n: int, y0: float = 0.0) -> np.ndarray | None:
    """``previous`` (a :class:`Result` or (n, 4) numbers [m], world) as (n, 4) float32
    heights, or None. A row is a pose (four finite heights within
    ``scene.MAX_LOCAL_COORDINATE`` of the local origin's height ``y0``) or four NaN (no pose:
    what an illegal vehicle reports without one); anything else (inf, a partly NaN row, a
    height beyond the limit) is a ValueError naming the first such vehicle."""
    if previous is None:
        return None
    h = previous.heights if isinstance(previous, Result) else np.asarray(previous)
    if not (np.issubdtype(h.dtype, np.floating) or np.issubdtype(h.dtype, np.integer)):
        raise TypeError(
            f"previous must be a Result or ({n}, 4) numeric heights [m], got dtype {h.dtype}"
        )
    if h.shape != (n, 4):
        raise ValueError(f"previous must be a Result or ({n}, 4) heights, got shape {h.shape}")
    with np.errstate(invalid="ignore"):
        near = np.abs(np.asarray(h, np.float64) - y0) <= MAX_LOCAL_COORDINATE  # NaN, inf: no
    good = near.all(axis=1) | np.isnan(h).all(axis=1)
    if not good.all():
        i = int(np.flatnonzero(~good)[0])
        raise ValueError(
            f"previous heights of vehicle {i} are {shown(h[i])} m: a previous pose is four "
            f"finite heights within {MAX_LOCAL_COORDINATE:g} m of the scene's local origin "
            f"height {y0:g} m, or four NaN for none ({int((~good).sum())} bad row(s))"
        )
    return np.ascontiguousarray(h, np.float32)


#: Key of the per-scene LRU of cached evaluators in ``scene._device_cache``.
EVALUATOR_CACHE = "evaluators"
#: Evaluators kept per scene (one per distinct device and option set, e.g. each ``tol``): the
#: least recently used is dropped first. Each holds a few small device arrays.
MAX_CACHED_EVALUATORS = 8
_evaluators_lock = threading.Lock()


def cached_evaluator(scene: Scene, device, options: EvaluateOptions) -> Evaluator:
    """The scene's :class:`Evaluator` for ``device`` and ``options``, from a bounded LRU
    (``MAX_CACHED_EVALUATORS`` a scene) kept in ``scene._device_cache``."""
    check_scene(scene)
    key = (resolve_device(device).alias, *options.key())
    with _evaluators_lock:
        cache = scene._device_cache.setdefault(EVALUATOR_CACHE, OrderedDict())
        ev = cache.get(key)
        if ev is not None:
            cache.move_to_end(key)
            return ev
    ev = Evaluator(scene, device=device, options=options)
    with _evaluators_lock:
        ev = cache.setdefault(key, ev)  # a concurrent caller may have made one first
        cache.move_to_end(key)
        while len(cache) > MAX_CACHED_EVALUATORS:
            cache.popitem(last=False)
    return ev
