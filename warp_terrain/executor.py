"""The one host loop (#22): work cut into pieces, run on worker threads (or one thread per
device), results merged in input order, progress reported, a failing piece named.

Every host loop of the package runs through :class:`Executor`: ``evaluate``'s CPU shards and
spatial tiles and its CUDA host pipeline (:meth:`Executor.stream` drives the slots of
:mod:`warp_terrain.transfer`), ``mobility_map``'s pieces of cells, the local sweep's route
shards and the device list of a multi-device sweep. The pieces' kernel inputs are converted
once, at the loop's edge (:mod:`warp_terrain.conversions`); the executor never looks inside
a piece.

Also here: cutting ``range(n)`` into ``[start, stop)`` ranges (:func:`shard_bounds`,
:func:`part_bounds`) and the kept thread pools (:func:`worker_pool`).
"""

from __future__ import annotations

import math
import os
import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable, Iterable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from queue import Empty, SimpleQueue
from typing import Any, TypeVar

import numpy as np

P = TypeVar("P")  # a piece
R = TypeVar("R")  # its result
S = TypeVar("S")  # a slot (Executor.stream)
#: Thread pools kept (one per distinct ``workers`` value, least recently used dropped first):
#: a process that calls with workers=1..64 keeps the threads of four pools, not of 64.
MAX_POOLS = 4

_pools: OrderedDict[int, ThreadPoolExecutor] = OrderedDict()
_pools_lock = threading.Lock()


def _forget_pools_in_child() -> None:
    """A forked child has none of the parent's threads: its pools start afresh (a pool whose
    threads were not forked would take work and never run it)."""
    global _pools_lock
    _pools.clear()
    _pools_lock = threading.Lock()


os.register_at_fork(after_in_child=_forget_pools_in_child)


def shard_bounds(n: int, chunk: int, workers: int, min_shard: int = 1) -> list[tuple[int, int]]:
    """``[start, stop)`` ranges covering ``range(n)``: none longer than ``chunk``, and at least
    ``workers`` of them when every shard can still hold ``min_shard`` items."""
    if n <= 0:
        return []
    pieces = max(math.ceil(n / chunk), min(workers, math.ceil(n / min_shard)), 1)
    edges = np.linspace(0, n, pieces + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]


def worker_pool(workers: int) -> ThreadPoolExecutor:
    """A pool of ``workers`` threads kept for later calls, so a batch does not start its
    threads anew (~0.1 ms a thread). At most ``MAX_POOLS`` pools (one per size) are kept, the
    least recently used dropped first; a dropped pool's threads end once no caller holds it
    (a caller using it meanwhile is not disturbed). Tasks must not wait on tasks of the same
    pool; concurrent callers share its threads."""
    with _pools_lock:
        pool = _pools.get(workers)
        if pool is None:
            pool = _pools[workers] = ThreadPoolExecutor(workers, thread_name_prefix="warp_terrain")
        _pools.move_to_end(workers)
        while len(_pools) > MAX_POOLS:
            # no shutdown(): a caller may still be mapping on it. Its threads hold only a weak
            # reference to it and exit when it is collected.
            _pools.popitem(last=False)
        return pool


#: Fewest items of one column worth a host thread of their own (fleet checks, the CUDA
#: pipeline's fills and copy-outs).
MIN_PART = 1 << 16


def part_bounds(m: int, parts: int, min_part: int = MIN_PART) -> list[tuple[int, int]]:
    """``[a, b)`` ranges covering ``range(m)`` for host threads: at most ``parts``, each of at
    least ``min_part`` items (one range when ``m`` is small)."""
    if m <= 0:
        return []
    k = max(1, min(parts, m // max(min_part, 1)))
    edges = [m * i // k for i in range(k + 1)]
    return [(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True) if b > a]


def span(bounds: tuple[int, int]) -> int:
    """Items in the range ``bounds = (start, stop)`` (a piece's ``size``)."""
    return bounds[1] - bounds[0]


def describe(piece: Any) -> str:
    """A piece as an error note names it: ``[start, stop)`` for a range, else its ``repr``
    (cut at 80 characters)."""
    if isinstance(piece, tuple) and len(piece) == 2 and all(isinstance(v, int) for v in piece):
        return f"[{piece[0]}, {piece[1]})"
    text = repr(piece)
    return text if len(text) <= 80 else text[:77] + "..."


def name_piece(exc: BaseException, what: str, index: int, count: int, piece: Any) -> None:
    """Add a note naming the piece to ``exc`` (its type and message unchanged: the note shows
    in the traceback, under the message)."""
    note = f"(in {what} {index} of {count}, counting from 0: {describe(piece)})"
    if hasattr(exc, "add_note"):  # Python >= 3.11
        exc.add_note(note)
    else:
        exc.__notes__ = [*getattr(exc, "__notes__", []), note]


@dataclass(frozen=True)
class Executor:
    """Runs pieces of work on worker threads and merges their results in input order.

    Args:
        workers: host threads, >= 1 (1: every piece on the calling thread, in order). The
            threads are the kept pool of that size (:func:`worker_pool`): a piece must not
            wait for other work on the same pool.
        what: what a piece is ("shard", "tile", ...), for the note an error gets.

    A piece's result never depends on the thread that ran it or on ``workers`` (each piece
    is computed on its own), so results are bit for bit those of one thread.
    """

    workers: int = 1
    what: str = "piece"

    def threads(self, n: int) -> int:
        """Threads that :meth:`run` uses for ``n`` pieces (1: the calling thread)."""
        return 1 if self.workers <= 1 or n <= 1 else min(self.workers, n)

    def run(
        self,
        fn: Callable[..., R],
        pieces: Iterable[P],
        *,
        state: Callable[[], Any] | None = None,
        size: Callable[[P], int] | None = None,
        report: Callable[[int], None] | None = None,
    ) -> list[R]:
        """``fn(piece)`` for every piece (``fn(state, piece)`` with ``state``), results in the
        pieces' order.

        Threads take the pieces in order as they come free (the small last ones balance the
        load). After a piece raises, no thread takes another; the error of the first failed
        piece in input order is raised, with a note naming it (:func:`name_piece`).

        Args:
            state: made once per thread (``state()``) before its first piece and handed to
                each piece it runs: per-thread buffers.
            size, report: ``report(size(piece))`` after each piece of non-zero size (the
                progress of :func:`warp_terrain.progress.reporting`).
        """
        pieces = list(pieces)
        queue: SimpleQueue = SimpleQueue()
        for item in enumerate(pieces):
            queue.put(item)
        results: list = [None] * len(pieces)
        failed: list[tuple[int, BaseException]] = []
        job = _Job(self.what, fn, state, size, report, results, failed, len(pieces))
        threads = self.threads(len(pieces))
        if threads == 1:
            job.work(queue)
        else:
            pool = worker_pool(self.workers)
            for f in [pool.submit(job.work, queue) for _ in range(threads)]:
                f.result()
        job.raise_first()
        return results

    def map(self, fn: Callable[[P], R], pieces: Iterable[P]) -> list[R]:
        """:meth:`run` without state or progress (for a ``parallel_map`` argument)."""
        return self.run(fn, pieces)

    def run_lanes(
        self, fn: Callable[[P], R], pieces: Sequence[P], lanes: Sequence[Hashable]
    ) -> list[R]:
        """``fn(piece)`` for every piece, ``pieces[i]`` on the thread of lane ``lanes[i]``
        (e.g. its device): a lane's pieces one after another in input order, the lanes at
        once, each on a thread of its own (a fresh pool, so a piece may use the kept pools:
        a CPU device's sweep does). Results in the pieces' order; errors as :meth:`run`'s."""
        if len(lanes) != len(pieces):
            raise ValueError(f"{len(pieces)} pieces but {len(lanes)} lanes")
        queues: dict[Hashable, SimpleQueue] = {}
        for item, lane in zip(enumerate(pieces), lanes, strict=True):
            queues.setdefault(lane, SimpleQueue()).put(item)
        results: list = [None] * len(pieces)
        failed: list[tuple[int, BaseException]] = []
        job = _Job(self.what, fn, None, None, None, results, failed, len(pieces))
        if len(queues) == 1:
            job.work(next(iter(queues.values())))
        else:
            with ThreadPoolExecutor(len(queues), thread_name_prefix="warp_terrain_lane") as pool:
                for f in [pool.submit(job.work, q) for q in queues.values()]:
                    f.result()
        job.raise_first()
        return results

    def stream(
        self,
        pieces: Sequence[P],
        slots: Sequence[S],
        *,
        fill: Callable[[S, P], list[Callable[[], None]]],
        launch: Callable[[S, P], None],
        collect: Callable[[S, P], list[Callable[[], None]]],
        size: Callable[[P], int] | None = None,
        report: Callable[[int], None] | None = None,
    ) -> None:
        """Pieces through ``slots`` in turn (piece i in slot ``i % len(slots)``), so that up
        to ``len(slots)`` pieces are in flight on a device while the host works on others
        (the CUDA host pipeline, :mod:`warp_terrain.transfer`):

        * ``fill(slot, piece)``: host tasks writing the piece's inputs into the slot;
        * ``launch(slot, piece)``: queues the piece's device work and returns without waiting;
        * ``collect(slot, piece)``: waits for the slot's piece; host tasks copying it out.

        A slot is reused once its piece is collected: that piece's copy-out tasks and the next
        piece's fill tasks run together on the threads (one hand-off a round).
        ``report(size(piece))`` once a piece is copied out. An error gets a note naming the
        piece whose step raised it (the caller waits for whatever is still in flight)."""
        busy: list[tuple[int, P]] = []  # pieces in flight, oldest first
        n = len(pieces)
        for i, piece in enumerate(pieces):
            slot = slots[i % len(slots)]
            done = busy.pop(0) if len(busy) == len(slots) else None
            with _naming(self.what, i if done is None else done[0], n,
                         piece if done is None else done[1]):  # fmt: skip
                tasks = [] if done is None else collect(slot, done[1])
            with _naming(self.what, i, n, piece):
                self._parallel(tasks + fill(slot, piece))
            if done is not None and report is not None and size is not None:
                report(size(done[1]))
            with _naming(self.what, i, n, piece):
                launch(slot, piece)
            busy.append((i, piece))
        for i, piece in busy:
            with _naming(self.what, i, n, piece):
                self._parallel(collect(slots[i % len(slots)], piece))
            if report is not None and size is not None:
                report(size(piece))

    def _parallel(self, tasks: list[Callable[[], None]]) -> None:
        """Run small host tasks (no results) on the pool, or here when there is one."""
        if self.workers <= 1 or len(tasks) < 2:
            for t in tasks:
                t()
        else:
            pool = worker_pool(self.workers)
            for f in [pool.submit(t) for t in tasks]:
                f.result()


@contextmanager
def _naming(what: str, index: int, count: int, piece: Any) -> Iterator[None]:
    """An exception raised inside gets :func:`name_piece`'s note."""
    try:
        yield
    except BaseException as exc:
        name_piece(exc, what, index, count, piece)
        raise


@dataclass
class _Job:
    """One :meth:`Executor.run` / :meth:`Executor.run_lanes` call's shared state."""

    what: str
    fn: Callable
    state: Callable[[], Any] | None
    size: Callable[[Any], int] | None
    report: Callable[[int], None] | None
    results: list
    failed: list[tuple[int, BaseException]]
    count: int

    def work(self, queue: SimpleQueue) -> None:
        """Take pieces from ``queue`` until it is empty or a piece (anywhere) failed; the
        thread's state is made when it takes its first piece."""
        fn, size, report = self.fn, self.size, self.report
        state = None
        while not self.failed:
            try:
                i, piece = queue.get_nowait()
            except Empty:
                return
            try:
                if self.state is None:
                    self.results[i] = fn(piece)
                else:
                    if state is None:
                        state = self.state()
                    self.results[i] = fn(state, piece)
            except BaseException as exc:  # raised by raise_first, after the others stop
                name_piece(exc, self.what, i, self.count, piece)
                self.failed.append((i, exc))
                return
            if report is not None and size is not None:
                k = size(piece)
                if k:
                    report(k)

    def raise_first(self) -> None:
        """Raise the error of the first failed piece in input order."""
        if self.failed:
            raise min(self.failed, key=lambda f: f[0])[1]
