"""Monte-Carlo route sweeps (SPEC §10): many seeded routes stepped across the terrain at once.

``sweep(scene, routes, steps=..., dt=...) -> SweepResult``. Randomness comes from (seed, route
id, step) alone, so a route's result is the same bit for bit alone or in a batch, in any route
or step chunking, with any number of CPU threads, and on any machine with the same device kind.

Layout (each module imports only those above it):

* :mod:`.routes` — :class:`Routes`, the input.
* :mod:`.result` — :class:`SweepResult`, :class:`Trajectory`, the table columns, merging shards.
* :mod:`.local` — the local engine: shards on one device, CPU threads over a shard queue.
* :mod:`.devices` — one sweep over several devices (a thread per device, the local engine each).
* :mod:`.api` — :func:`sweep`: checks, then the local engine, several devices or the Ray engine
  (:mod:`warp_terrain.distributed`, which builds on the modules above).
"""

from .api import sweep
from .result import (
    BLOCKED_BY_CAUSE,
    RECORD_BYTES,
    RESULT_COLUMNS,
    TRAJ_FIELDS,
    SweepResult,
    Trajectory,
    merge_results,
)
from .routes import ROUTE_FIELDS, Routes

__all__ = [
    "BLOCKED_BY_CAUSE",
    "RECORD_BYTES",
    "RESULT_COLUMNS",
    "ROUTE_FIELDS",
    "TRAJ_FIELDS",
    "Routes",
    "SweepResult",
    "Trajectory",
    "merge_results",
    "sweep",
]
