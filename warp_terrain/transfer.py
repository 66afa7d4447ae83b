"""The CUDA host-array path as a pipeline: pieces of a batch cycle through ``SLOTS`` slots,
each a ``wp.Stream`` with its own pinned host staging buffers, device arrays and working
arrays, so one piece's host->device copies, another's kernels and a third's device->host
copies run at once while host threads fill and empty the pinned buffers.

Per piece, in slot ``s = i % SLOTS``, the loop being the executor's
(:meth:`warp_terrain.executor.Executor.stream`, driving :meth:`HostPipeline.run`'s steps):

1. wait for the slot's previous piece (its event), finish its launch (the special count; a
   second round and a fresh download only when the count outgrew the rows allocated ahead)
   and copy its outputs from pinned memory into the :class:`~warp_terrain.result.Result`
   (heights made world: :func:`~warp_terrain.conversions.to_host`);
2. fill the slot's pinned inputs from the fleet's columns (world -> local float32 and
   degrees -> radians written straight into them by
   :func:`~warp_terrain.conversions.to_kernel`, which the chunked CPU path calls too: the
   same bits);
3. on the slot's stream: the host->device copies, the schedule's launch (the ``enqueue``
   function the evaluator hands in), the device->host copies of every output, an event.

Steps 1-2 of a piece overlap the device's work on the other slots' pieces; the host waits
only on a slot's own event or stream, never for the whole device.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from functools import partial

import numpy as np
import warp as wp

from .conversions import KERNEL_INPUTS, to_host, to_kernel
from .executor import Executor, part_bounds, span
from .fleet import POSITION_FIELDS, Fleet
from .result import OUTPUT_FIELDS, DeviceResult, Result
from .schedules import Scratch

#: Slots (stream + buffers) the pieces cycle through: one copying in, one computing, one
#: copying out.
SLOTS = 3
#: A batch is cut into at least this many pieces (so copies overlap kernels) ...
MIN_PIECES = 4
#: ... of at least this many vehicles (a launch costs ~0.3 ms of host time) ...
MIN_PIECE = 1 << 16
#: ... and at most this many (pinned and device memory: ~130 B a vehicle a slot), or the
#: caller's chunk size when smaller.
MAX_PIECE = 1 << 22


def piece_bounds(
    n: int,
    chunk: int,
    pieces: int | None = None,
    min_piece: int | None = None,
    max_piece: int | None = None,
) -> list[tuple[int, int]]:
    """``[start, stop)`` pieces covering ``range(n)``, all of one size but the last: at least
    ``pieces`` of them where each still holds ``min_piece`` vehicles, none longer than
    ``chunk`` or ``max_piece`` (``None``: the module's ``MIN_PIECES``, ``MIN_PIECE``,
    ``MAX_PIECE``, read at the call so a tuning run can set them)."""
    if n <= 0:
        return []
    pieces = MIN_PIECES if pieces is None else pieces
    min_piece = MIN_PIECE if min_piece is None else min_piece
    max_piece = MAX_PIECE if max_piece is None else max_piece
    size = max(1, min(chunk, max_piece, max(min_piece, -(-n // pieces))))
    return [(a, min(a + size, n)) for a in range(0, n, size)]


def transfer_bytes(fleet: Fleet, previous: bool) -> tuple[int, int]:
    """Bytes a vehicle the pipeline copies host->device and device->host for ``fleet`` (a
    shared length-1 column crosses once a piece, so it counts 0) and ``previous`` heights."""
    inputs = sum(4 for f in KERNEL_INPUTS.values() if len(getattr(fleet, f)) > 1)
    inputs += 16 if previous else 0
    outputs = sum(wp.types.type_size_in_bytes(DeviceResult.DTYPES[k]) for k in OUTPUT_FIELDS)
    return inputs, outputs


class Slot:
    """One stream of the pipeline and its buffers for pieces of up to ``capacity`` vehicles.

    Attributes:
        stream: its ``wp.Stream``; event: the ``wp.Event`` recorded after a piece's copies out.
        host_in, dev_in: pinned host / device float32 (capacity,) per ``KERNEL_INPUTS`` key.
        host_prev, dev_prev: pinned / device (capacity,) vec4 previous heights (first use).
        host_out, dev_out: pinned host / device :class:`DeviceResult` of ``capacity`` rows.
        scratch: the launch's working arrays.
        job: the piece in flight, ``(start, stop, pending)``, or None.
    """

    def __init__(self, capacity: int, device) -> None:
        self.capacity = capacity
        self.device = device
        cuda = self.pinned = device.is_cuda  # on the CPU (tests): no stream, plain buffers
        self.stream = wp.Stream(device) if cuda else None
        self.event = wp.Event(device) if cuda else None
        self.host_in = {k: _pinned(capacity, wp.float32, cuda) for k in KERNEL_INPUTS}
        self.dev_in = {k: wp.empty(capacity, dtype=float, device=device) for k in KERNEL_INPUTS}
        self.np_in = {k: a.numpy() for k, a in self.host_in.items()}
        self.host_prev = self.dev_prev = self.np_prev = None
        self.host_out = DeviceResult(
            **{k: _pinned(capacity, t, cuda) for k, t in DeviceResult.DTYPES.items()}
        )
        self.np_out = {k: getattr(self.host_out, k).numpy() for k in OUTPUT_FIELDS}
        self.dev_out = DeviceResult.allocate(capacity, device)
        self.scratch = Scratch.allocate(capacity, device)
        self.job: tuple[int, int, object] | None = None
        self._views: dict = {}

    def previous_buffers(self) -> None:
        if self.host_prev is None:
            self.host_prev = _pinned(self.capacity, wp.vec4, self.pinned)
            self.dev_prev = wp.empty(self.capacity, dtype=wp.vec4, device=self.device)
            self.np_prev = self.host_prev.numpy()

    def views(self, m: int, shared: frozenset) -> tuple[dict, DeviceResult]:
        """The first m rows of the device inputs (1 row for ``shared`` columns) and outputs;
        made once per (m, shared) (a Warp view costs ~15 µs)."""
        key = (m, shared)
        if key not in self._views:
            if len(self._views) > 4:
                self._views.clear()
            arrays = {k: a[: 1 if k in shared else m] for k, a in self.dev_in.items()}
            self._views[key] = (arrays, self.dev_out.view(0, m))
        return self._views[key]


def _pinned(n: int, dtype, pinned: bool) -> wp.array:
    """(n,) host array of ``dtype``, page-locked when ``pinned`` (async copies from/to CUDA)."""
    return wp.empty(n, dtype=dtype, device="cpu", pinned=pinned)


class HostPipeline:
    """The slots of one evaluator for pieces of up to ``capacity`` vehicles (allocated once,
    reused by every later call that fits; a lock lets one call use them at a time)."""

    def __init__(self, capacity: int, device, slots: int | None = None) -> None:
        self.capacity = capacity
        self.device = device
        self.slots = [Slot(capacity, device) for _ in range(SLOTS if slots is None else slots)]
        self.lock = threading.Lock()
        wp.synchronize_device(device)  # the allocations, before the slots' streams use them

    def run(
        self,
        enqueue: Enqueue,
        fleet: Fleet,
        prev: np.ndarray | None,
        result: Result,
        origin: tuple[float, float, float],
        bounds: list[tuple[int, int]],
        executor: Executor,
        report: Callable[[int], None],
    ) -> tuple[int, int]:
        """Evaluate ``fleet``'s pieces ``bounds`` into ``result`` (world heights) through the
        slots, the loop being ``executor``'s (:meth:`~warp_terrain.executor.Executor.stream`;
        its threads fill and empty the pinned buffers).

        Args:
            enqueue: queues the schedule's launch over a piece's device arrays on the current
                stream (``Evaluator.enqueue``'s arguments ``fleet, out, previous, scratch``),
                returning its ``Pending`` or None.
            prev: (n, 4) float32 local previous heights, or None.
            origin: the scene's ``local_origin`` (the conversions at the loop's edge).

        Returns:
            The bytes copied host->device and device->host.
        """
        job = _Job(enqueue, fleet, prev, result, origin, executor.workers)
        try:
            executor.stream(bounds, self.slots, fill=job.fill, launch=job.launch,
                            collect=job.collect, size=span, report=report)  # fmt: skip
        finally:
            for slot in self.slots:  # after an error: nothing left in flight
                if slot.job is not None:
                    if slot.stream is not None:
                        wp.synchronize_stream(slot.stream)
                    slot.job = None
        return job.bytes[0], job.bytes[1]


#: ``Evaluator.enqueue`` as the pipeline calls it: ``(fleet, out, previous, scratch)``.
Enqueue = Callable[[dict, DeviceResult, "wp.array | None", Scratch], object]


class _Job:
    """One :meth:`HostPipeline.run` call: the steps of a piece in a slot, each a method the
    executor's :meth:`~warp_terrain.executor.Executor.stream` calls."""

    def __init__(self, enqueue: Enqueue, fleet: Fleet, prev, result: Result, origin,
                 threads: int) -> None:  # fmt: skip
        self.enqueue = enqueue
        self.fleet, self.prev, self.result, self.origin = fleet, prev, result, origin
        self.shared = frozenset(k for k, f in KERNEL_INPUTS.items() if len(getattr(fleet, f)) == 1)
        self.threads = threads
        self.bytes = [0, 0]

    def collect(self, slot: Slot, piece: tuple[int, int]) -> list[Callable[[], None]]:
        """Wait for the slot's piece, finish its launch (a second round and a fresh download
        when the special count outgrew the rows allocated ahead); the host tasks copying it
        into the result."""
        start, stop, pending = slot.job
        assert (start, stop) == piece
        if slot.event is not None:
            wp.synchronize_event(slot.event)
        if pending is not None and pending.finish(waited=True):  # a second round ran
            with wp.ScopedStream(slot.stream, sync_enter=False):
                self._download(slot, stop - start)
            if slot.stream is not None:
                wp.synchronize_stream(slot.stream)
        slot.job = None
        return self._copy_out_tasks(slot, start, stop)

    def launch(self, slot: Slot, piece: tuple[int, int]) -> None:
        """The piece's copies in, launch and copies out on the slot's stream, then its event."""
        start, stop = piece
        m = stop - start
        arrays, out = slot.views(m, self.shared)
        # sync_enter: after the work queued on the default stream (the scene's arrays)
        with wp.ScopedStream(slot.stream):
            for k, a in arrays.items():
                wp.copy(a, slot.host_in[k], count=a.shape[0], stream=slot.stream)
                self.bytes[0] += 4 * a.shape[0]
            previous = None
            if self.prev is not None:
                previous = slot.dev_prev[:m]
                wp.copy(previous, slot.host_prev, count=m, stream=slot.stream)
                self.bytes[0] += 16 * m
            pending = self.enqueue(arrays, out, previous, slot.scratch)
            self._download(slot, m)
            if slot.stream is not None:
                slot.stream.record_event(slot.event)
        slot.job = (start, stop, pending)

    def _download(self, slot: Slot, m: int) -> None:
        for k in OUTPUT_FIELDS:
            src = getattr(slot.dev_out, k)
            wp.copy(getattr(slot.host_out, k), src, count=m, stream=slot.stream)
            self.bytes[1] += m * wp.types.type_size_in_bytes(src.dtype)

    def fill(self, slot: Slot, piece: tuple[int, int]) -> list[Callable[[], None]]:
        """Host tasks writing piece [start, stop)'s kernel inputs into the slot's pinned
        buffers, converted at the loop's edge (:func:`~warp_terrain.conversions.to_kernel`:
        world -> local float32, degrees -> radians; the rest copied); previous heights."""
        start, stop = piece
        fleet, origin, tasks = self.fleet, self.origin, []
        for k, f in KERNEL_INPUTS.items():
            column, dst = getattr(fleet, f), slot.np_in[k]
            shared = k in self.shared
            ranges = [(0, 1)] if shared else part_bounds(stop - start, self.threads)
            for a, b in ranges:
                src = column[:1] if shared else column[start + a : start + b]
                tasks.append(partial(to_kernel, f, src, origin, dst[a:b]))
        if self.prev is not None:
            slot.previous_buffers()
            for a, b in part_bounds(stop - start, self.threads):
                tasks.append(_copy_task(slot.np_prev[a:b], self.prev[start + a : start + b]))
        return tasks

    def _copy_out_tasks(self, slot: Slot, start: int, stop: int) -> list[Callable[[], None]]:
        """Host tasks copying piece [start, stop)'s pinned outputs into the result; heights
        local -> world (:func:`~warp_terrain.conversions.to_host`) on the way."""
        tasks = []
        for k in OUTPUT_FIELDS:
            dst, src = getattr(self.result, k), slot.np_out[k]
            for a, b in part_bounds(stop - start, self.threads):
                tasks.append(partial(to_host, k, src[a:b], self.origin, dst[start + a : start + b]))
        return tasks


def _copy_task(dst: np.ndarray, src: np.ndarray):
    def copy() -> None:
        dst[...] = src

    return copy


assert set(POSITION_FIELDS) <= set(KERNEL_INPUTS)
