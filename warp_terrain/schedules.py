"""Launch schedules: how the tables' kernels run over a batch of vehicles already on a device.

One interface, :meth:`Schedule.launch` ``(kernels, n, batch, order, subset, scratch)``, two
schedules; results never depend on which runs (bit for bit on the CPU, to float rounding on
CUDA):

* :class:`OneKernel` — ``kernels/evaluate.py``'s one kernel, a thread per vehicle (the CPU
  default).
* :class:`MultiPass` — the passes of ``kernels/pipeline.py`` (the CUDA default): corner rays
  four threads a vehicle, the vehicles no feature governs finished in input order, the
  *special* vehicles (those a ridge or crater governs, < 1%) listed, their obstruction samples
  cast one thread a ray, then their tables. ``wait_for_count``: read the special count before
  passes 3-4 and launch exactly (the CPU, where reading it costs nothing), or queue them over
  rows allocated ahead and read the count once at the end (CUDA: no host wait in the middle).

Who runs a schedule over what — chunks, host<->device copies, CPU threads over input ranges or
spatial tiles — is :class:`warp_terrain.evaluator.Evaluator`'s job.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import warp as wp

from .blocks import block_dim
from .kernels import pipeline
from .kernels.evaluate import FleetArrays, evaluate_kernel
from .vehicle import KERNEL_FLEET_FIELDS

#: Most threads in one launch (Warp thread ids are int32); larger sample passes are split.
MAX_LAUNCH_THREADS = 2**31 - 1

#: On CUDA, passes 3-4 run before the special count is known, over sample rows allocated for
#: at least this many (or n / ``SAMPLE_ROWS_PER``) special vehicles; more run in a second round.
MIN_SAMPLE_ROWS = 1024
SAMPLE_ROWS_PER = 16

#: Threads of a CUDA pass 3 or 4 launch whose size the host does not know (they stride).
STRIDING_THREADS = 1 << 19


def fleet_arrays(fleet: dict[str, wp.array]) -> FleetArrays:
    """The kernels' :class:`FleetArrays` struct of a dict of :data:`KERNEL_FLEET_FIELDS`
    device arrays (no copies)."""
    arrays = FleetArrays()
    for k in KERNEL_FLEET_FIELDS:
        setattr(arrays, k, fleet[k])
    return arrays


@dataclass
class Kernels:
    """What every launch of one evaluator passes: the scene's ``Terrain`` struct, the
    ``TableOptions`` struct, K (host int) and the device; empty arrays for "none"."""

    terrain: Any
    table: Any
    samples: int
    device: Any
    empty_int: wp.array = field(init=False)
    empty_vec4: wp.array = field(init=False)

    def __post_init__(self) -> None:
        self.empty_int = wp.empty(0, dtype=int, device=self.device)
        self.empty_vec4 = wp.empty(0, dtype=wp.vec4, device=self.device)


@dataclass
class Batch:
    """The kernels' per-batch arguments, made once per chunk (a struct costs Python time, and a
    CPU chunk launches many tiles): the fleet and output structs, the (V,) vec4 previous
    heights (empty: none) and V, the outputs' length."""

    vehicles: FleetArrays
    previous: wp.array
    outputs: Any  # kernels.evaluate.Outputs
    size: int


@dataclass
class PassBuffers:
    """Per-vehicle arrays of the multi-pass launch for ``capacity`` vehicles, row i = vehicle i
    (input index), so disjoint sets of vehicles (CPU tiles) may share them.

    Attributes:
        corner_heights: pass 1 corner rays, float32 (capacity, 4).
        governing: pass 1 governing feature, int32 (capacity,).
        special: pass 2 mark, int32 (capacity,): 1 = special (left to passes 3-4).
    """

    corner_heights: wp.array
    governing: wp.array
    special: wp.array
    _prefixes: dict = field(default_factory=dict, repr=False)

    @classmethod
    def allocate(cls, capacity: int, device) -> PassBuffers:
        return cls(
            corner_heights=wp.empty((capacity, 4), dtype=float, device=device),
            governing=wp.empty(capacity, dtype=int, device=device),
            special=wp.empty(capacity, dtype=int, device=device),
        )

    @property
    def capacity(self) -> int:
        return self.special.shape[0]

    def prefix(self, name: str, n: int, dtype=None) -> wp.array:
        """The first n rows of array ``name`` (as ``dtype`` rows if given), made once per n:
        a Warp array view costs ~15 µs of Python, and a launch takes several."""
        return _prefix(self, name, n, dtype)


@dataclass
class SpecialList:
    """The special vehicles of one launch, in processing order, for up to ``capacity``
    vehicles visited.

    Attributes:
        in_order: pass 2b, the special marks in processing order, int32 (capacity,).
        rows: their inclusive scan, int32 (capacity,): special position t is row rows[t] - 1.
        vehicles: the special vehicles' input indices, by row, int32 (capacity,).
        sample_heights: pass 3 output, float32 (>= S, 4 K); grows to the largest S seen.
        count_host: the special count S read back, int32 (1,) (pinned host memory on CUDA).
    """

    in_order: wp.array
    rows: wp.array
    vehicles: wp.array
    sample_heights: wp.array
    count_host: wp.array | None = None
    _prefixes: dict = field(default_factory=dict, repr=False)

    @classmethod
    def allocate(cls, capacity: int, device) -> SpecialList:
        return cls(
            **{k: wp.empty(capacity, dtype=int, device=device) for k in ("in_order", "rows", "vehicles")},
            sample_heights=wp.empty((0, 0), dtype=float, device=device),
        )  # fmt: skip

    @property
    def capacity(self) -> int:
        return self.rows.shape[0]

    def prefix(self, name: str, n: int) -> wp.array:
        """The first n rows of array ``name``, made once per n (see :meth:`PassBuffers.prefix`)."""
        return _prefix(self, name, n, None)

    def grow_samples(self, rows: int, samples: int) -> int:
        """Make ``sample_heights`` hold at least ``rows`` rows of 4 K; returns its rows."""
        shape = self.sample_heights.shape
        if shape[0] < rows or shape[1] != 4 * samples:
            rows = max(rows, shape[0] if shape[1] == 4 * samples else 0)
            self.sample_heights = wp.empty(
                (rows, 4 * samples), dtype=float, device=self.rows.device
            )
        return self.sample_heights.shape[0]

    def copy_count(self, rows: wp.array, n: int) -> None:
        """Queue the copy of the special count (the scan's last element) into ``count_host``
        on the device's current stream; no wait."""
        if self.count_host is None:
            self.count_host = wp.empty(1, dtype=int, device="cpu", pinned=rows.device.is_cuda)
        wp.copy(self.count_host, rows, src_offset=n - 1, count=1)

    def counted(self) -> int:
        """The count :meth:`copy_count` copied (the caller has waited for its stream)."""
        return int(self.count_host.numpy()[0])

    def read_count(self, rows: wp.array, n: int) -> int:
        """The special count; waits for the device's current stream (not the whole device:
        other streams, e.g. the host pipeline's other slots, keep running)."""
        self.copy_count(rows, n)
        wp.synchronize_stream(rows.device)
        return self.counted()


def _prefix(buffers, name: str, n: int, dtype) -> wp.array:
    key = (name, n, dtype)
    if key not in buffers._prefixes:
        view = getattr(buffers, name)[:n]
        buffers._prefixes[key] = view if dtype is None else view.view(dtype)
    return buffers._prefixes[key]


@dataclass
class Scratch:
    """Per-launch working arrays for up to ``capacity`` vehicles; reuse across launches.

    Attributes:
        keys, order: Morton sort buffers, int32 (2 * capacity,).
        passes: the multi-pass launch's per-vehicle arrays (allocated on first use).
        special: its list of special vehicles (allocated on first use).
    """

    keys: wp.array
    order: wp.array
    passes: PassBuffers | None = None
    special: SpecialList | None = None

    @classmethod
    def allocate(cls, capacity: int, device) -> Scratch:
        return cls(
            keys=wp.empty(2 * capacity, dtype=int, device=device),
            order=wp.empty(2 * capacity, dtype=int, device=device),
        )

    @property
    def capacity(self) -> int:
        return self.keys.shape[0] // 2

    def for_tile(self) -> Scratch:
        """Scratch of one CPU tile of a batch: these per-vehicle arrays (tiles are disjoint
        sets of vehicles), its own list of special vehicles; no sort buffers (a tile comes in
        order)."""
        return Scratch(self.keys, self.order, self.passes)


class Schedule:
    """How the tables' kernels run over the n vehicles of a batch (the module docstring)."""

    #: Needs :class:`Scratch` working arrays beyond the sort buffers.
    needs_scratch = False
    #: The multi-pass launch (recorded in a result's provenance as ``multipass``).
    multipass = False

    def launch(
        self,
        kernels: Kernels,
        n: int,
        batch: Batch,
        order: wp.array,
        subset: bool,
        scratch: Scratch | None,
    ) -> None:
        """Run the tables for n vehicles: those of ``order`` (input indices, in processing
        order) or, with ``order`` empty, all ``batch.size`` in input order. ``subset``:
        ``order`` lists only some of the batch's vehicles (a CPU tile, a caller's order)."""
        pending = self.enqueue(kernels, n, batch, order, subset, scratch)
        if pending is not None:
            pending.finish()

    def enqueue(
        self,
        kernels: Kernels,
        n: int,
        batch: Batch,
        order: wp.array,
        subset: bool,
        scratch: Scratch | None,
    ) -> Pending | None:
        """:meth:`launch` without its host wait: queue the work on the device's current
        stream and return what is left to do once that stream is done (:class:`Pending`), or
        None when nothing is. The host pipeline (:mod:`warp_terrain.transfer`) queues the next
        chunk before finishing this one."""
        raise NotImplementedError

    def shared_scratch(self, size: int, device) -> Scratch | None:
        """Working arrays the CPU tiles of a batch of ``size`` vehicles share (each tile takes
        :meth:`Scratch.for_tile`), or None when the schedule needs none."""
        return None

    def modules(self) -> tuple:
        """The kernel modules it launches (loaded before threads launch them)."""
        return (evaluate_kernel.module,)

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class Pending:
    """The end of a multi-pass launch queued on ``stream`` (None on the CPU) ahead of the
    special count: :meth:`finish` waits for the stream, reads the count and, when it outgrew
    the ``capacity`` sample rows allocated ahead, queues the second round on that stream.

    Args:
        stream: the ``wp.Stream`` the launch was queued on (None: CPU, nothing to wait for).
        special: the launch's :class:`SpecialList` (its ``count_host`` receives the count).
        capacity: sample rows passes 3-4 ran over.
        second_round: ``second_round(capacity, count)`` queues passes 3-4 for rows
            [capacity, count) on the current stream.
    """

    def __init__(self, stream, special: SpecialList, capacity: int, second_round) -> None:
        self.stream = stream
        self.special = special
        self.capacity = capacity
        self.second_round = second_round

    def finish(self, waited: bool = False) -> bool:
        """Read the count (waiting for the stream unless ``waited``: the caller already did);
        True when a second round was queued (the outputs change after it, on ``stream``)."""
        if self.stream is not None and not waited:
            wp.synchronize_stream(self.stream)
        count = self.special.counted()
        if count <= self.capacity:
            return False
        if self.stream is None:
            self.second_round(self.capacity, count)
        else:
            with wp.ScopedStream(self.stream, sync_enter=False):
                self.second_round(self.capacity, count)
        return True


class OneKernel(Schedule):
    """``evaluate_kernel``: everything in one launch, one thread per vehicle."""

    def enqueue(self, kernels, n, batch, order, subset, scratch) -> None:
        wp.launch(
            evaluate_kernel,
            dim=n,
            inputs=[kernels.terrain, kernels.table, batch.vehicles, batch.previous, order],
            outputs=[batch.outputs],
            device=kernels.device,
            block_dim=block_dim("evaluate", kernels.device),
        )


class MultiPass(Schedule):
    """The passes of ``kernels/pipeline.py`` (module docstring).

    Args:
        wait_for_count: read the special count before passes 3-4 and launch exactly one
            thread per ray and row (the CPU default), or queue them over rows allocated ahead
            with striding threads, reading the count once at the end and running a second round
            only if it outgrew the rows (the CUDA default: the host never waits mid-way).
    """

    needs_scratch = True
    multipass = True

    def __init__(self, wait_for_count: bool) -> None:
        self.wait_for_count = bool(wait_for_count)

    def __repr__(self) -> str:
        return f"MultiPass(wait_for_count={self.wait_for_count})"

    def shared_scratch(self, size: int, device) -> Scratch:
        empty = wp.empty(0, dtype=int, device=device)
        return Scratch(empty, empty, PassBuffers.allocate(size, device))

    def modules(self) -> tuple:
        return (pipeline.corner_rays_kernel.module,)

    def enqueue(self, kernels, n, batch, order, subset, scratch) -> Pending | None:
        """On CUDA without ``wait_for_count`` the host waits once, at the end (the special
        count): that wait and a second round are the returned :class:`Pending`'s."""
        if scratch.passes is None or scratch.passes.capacity < batch.size:
            scratch.passes = PassBuffers.allocate(batch.size, kernels.device)
        if scratch.special is None or scratch.special.capacity < n:
            scratch.special = SpecialList.allocate(n, kernels.device)
        per_vehicle, special = scratch.passes, scratch.special
        corner_heights = self._corner_pass(kernels, n, batch, order, per_vehicle)  # 1
        visit = order if subset else kernels.empty_int
        self._ordinary_pass(kernels, n, batch, visit, corner_heights, per_vehicle)  # 2
        rows = self._list_special(kernels, n, order, per_vehicle, special)  # 2b, 2c
        run = (kernels, batch, corner_heights, rows, n, per_vehicle, special)
        if self.wait_for_count:  # reading the count costs nothing (CPU): launch exactly
            count = special.read_count(rows, n)
            special.grow_samples(count, kernels.samples)
            self._special_passes(*run, 0, count, exact=True)
            return None
        # No host wait in the middle. Passes 3-4 run over the sample rows there are (the
        # kernels read the count on the device and stop there); the count read at the end
        # says whether more rows were needed, which then run in a second round.
        capacity = special.grow_samples(max(MIN_SAMPLE_ROWS, n // SAMPLE_ROWS_PER), kernels.samples)
        self._special_passes(*run, 0, capacity, exact=False)
        special.copy_count(rows, n)

        def second_round(begin: int, count: int) -> None:
            special.grow_samples(count, kernels.samples)
            self._special_passes(*run, begin, count, exact=False)

        stream = kernels.device.stream if kernels.device.is_cuda else None
        return Pending(stream, special, capacity, second_round)

    def _corner_pass(self, kernels, n, batch, order, per_vehicle) -> wp.array:
        """Pass 1 for the n vehicles of ``order``: corner heights and governing features;
        returns the (V,) vec4 view of the corner heights."""
        wp.launch(
            pipeline.corner_rays_kernel,
            dim=4 * n,
            inputs=[kernels.terrain, kernels.table, batch.vehicles, order],
            outputs=[per_vehicle.prefix("corner_heights", batch.size), per_vehicle.governing],
            device=kernels.device,
            block_dim=block_dim("corner_rays", kernels.device),
        )
        return per_vehicle.prefix("corner_heights", batch.size, wp.vec4)

    def _ordinary_pass(self, kernels, n, batch, visit, corner_heights, per_vehicle) -> None:
        """Pass 2 for n vehicles (``visit``, or all in input order): the vehicles no feature
        governs finish; the others are marked special."""
        wp.launch(
            pipeline.ordinary_kernel,
            dim=n,
            inputs=[
                *(kernels.terrain, kernels.table, batch.vehicles, batch.previous, visit),
                *(corner_heights, per_vehicle.governing),
            ],
            outputs=[per_vehicle.special, batch.outputs],
            device=kernels.device,
            block_dim=block_dim("ordinary", kernels.device),
        )

    def _list_special(self, kernels, n, order, per_vehicle, special) -> wp.array:
        """Passes 2b-2c: the special vehicles among the n of ``order`` listed in processing
        order; returns the inclusive scan of their marks (its last element: the count)."""
        marks = special.prefix("in_order", n)
        if order.shape[0] > 0:
            wp.launch(
                pipeline.flags_in_order_kernel,
                dim=n,
                inputs=[per_vehicle.special, order],
                outputs=[marks],
                device=kernels.device,
            )
        else:
            marks = per_vehicle.prefix("special", n)
        rows = special.prefix("rows", n)
        wp.utils.array_scan(marks, rows, inclusive=True)
        wp.launch(
            pipeline.compact_kernel,
            dim=n,
            inputs=[marks, rows, order],
            outputs=[special.vehicles],
            device=kernels.device,
        )
        return rows

    def _special_passes(
        self, kernels, batch, corner_heights, rows, n, per_vehicle, special, begin, end, exact,
    ):  # fmt: skip
        """Passes 3-4 for special rows [begin, min(end, count)). ``exact``: ``end`` is the count,
        so launch one thread per ray and per row; else a fixed number that stride."""
        per_row = 4 * kernels.samples
        rows_per_launch = max(1, MAX_LAUNCH_THREADS // per_row)
        for first in range(begin, end, rows_per_launch):
            last = min(first + rows_per_launch, end)
            threads = (last - first) * per_row
            if not exact:
                threads = min(threads, STRIDING_THREADS)
            wp.launch(
                pipeline.sample_rays_kernel,
                dim=threads,
                inputs=[kernels.terrain, kernels.table, batch.vehicles, per_vehicle.governing,
                        special.vehicles, rows, n, first, last, threads],
                outputs=[special.sample_heights],
                device=kernels.device,
                block_dim=block_dim("sample_rays", kernels.device),
            )  # fmt: skip  # pass 3
        threads = end - begin if exact else min(end - begin, STRIDING_THREADS)
        if threads > 0:
            # pass 4 reads row r of the samples at .ptr + r * 4 K floats (grow_samples: C order)
            wp.launch(
                pipeline.special_kernel,
                dim=threads,
                inputs=[kernels.terrain, kernels.table, batch.vehicles, batch.previous,
                        corner_heights, per_vehicle.governing, special.vehicles, rows, n,
                        begin, end, threads, special.sample_heights.ptr],
                outputs=[batch.outputs],
                device=kernels.device,
                block_dim=block_dim("special", kernels.device),
            )  # fmt: skip  # pass 4


def default_schedule(device, multipass: bool | None) -> Schedule:
    """The multi-pass launch on CUDA (or with ``multipass=True``), the one kernel otherwise;
    the multi-pass launch waits for the special count on the CPU only."""
    if multipass is None:
        multipass = device.is_cuda
    return MultiPass(wait_for_count=device.is_cpu) if multipass else OneKernel()
