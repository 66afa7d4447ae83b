"""Route sweeps spread over a Ray cluster (SPEC §10: same results in any number of processes).

``sweep_ray(scene, routes, steps=..., dt=...)`` (or ``sweep(..., engine="ray")``) cuts the
routes into chunks of ``chunk_routes`` and runs every chunk as one Ray task with the local
engine (:func:`warp_terrain.sweep` on one CPU core, or one GPU). The scene goes into the object
store once (``ray.put``; pickled without its device cache) and each worker process keeps the
last scene it unpickled, so its BVH is built once per worker, not once per chunk. The driver
merges the chunks in route order; since every random draw comes from (seed, route id, step),
the merged result equals the single-process one bit for bit on the same device kind.

Fault tolerance: a task whose worker dies is run again (``max_retries``). With
``checkpoint_dir`` the driver saves every finished chunk; ``resume=True`` loads the chunks that
prove to be this sweep's and runs only the others.

Checkpoint layout (format 2), in ``checkpoint_dir/chunks/``:

* ``manifest.json``: ``{"format": 2, "sweep_id": ..., "params": {...}}``. ``params`` is every
  input a chunk's numbers depend on: the scene's SHA-256 (mesh, features, crater refinement),
  the routes' SHA-256 and each route field (its value when shared by all routes, else its
  SHA-256), steps, dt, seed, record_every, samples, tol, hull_check, hull_grid, the device kind,
  chunk_routes and the warp_terrain and Warp versions. ``sweep_id`` is the SHA-256 of
  ``params``. (``chunk_steps``, ``workers``, ``max_record_bytes`` and ``sort`` never change a
  result.)
* ``chunk_NNNNN.npz`` (NumPy, no pickles): the chunk's ``SweepResult`` columns and trajectory
  arrays, plus an ``identity`` JSON string: format, sweep_id, chunk index, route range
  [start, stop), the result's steps/dt/seed/device and the SHA-256 of every array in it.

Every file is written to a temporary file in the same folder, fsynced, renamed into place and
the folder fsynced, so a crash leaves the old file or the whole new one; temporaries of a
killed writer are removed when the folder is next opened. On resume a chunk is loaded only if
it can be read and its identity matches this sweep, this chunk and this route range, its route
ids match and its checksum matches its arrays; any other chunk (truncated, zero bytes, another
sweep's, edited) is run again and a :class:`CheckpointWarning` says which and why. A resume with
other parameters is refused with a ValueError naming every one that changed; a fresh
(non-resume) sweep into a folder holding the checkpoint of a different sweep is refused before
any work (its chunks are not deleted).

Ray is an optional dependency (``pip install "warp-terrain[ray]"``), imported only here.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from ._version import __version__
from .checks import atomic_path, check_output_dir, remove_temporaries
from .device_scene import resolve_device
from .options import (
    DEFAULT_CHUNK_STEPS,
    DEFAULT_MAX_RECORD_BYTES,
    MAX_CHUNK_ROUTES,
    MAX_RETRIES,
    SweepOptions,
    check_scene,
    int_option,
    seed_value,
    sweep_options,
)
from .progress import progress_reporter as _progress
from .result import scene_sha256
from .scene import Scene
from .sweep.local import DEFAULT_CHUNK_ROUTES, run_local
from .sweep.result import RESULT_COLUMNS, TRAJ_FIELDS, SweepResult, Trajectory, merge_results
from .sweep.routes import ROUTE_FIELDS, Routes

#: Version of the checkpoint layout (manifest + chunk files).
CHECKPOINT_FORMAT = 2
CHUNK_DIR = "chunks"
MANIFEST = "manifest.json"
#: Chunks per task slot when ``chunk_routes`` is not given (load balance vs overhead).
CHUNKS_PER_SLOT = 4
#: Damaged chunks named one by one in a :class:`CheckpointWarning` (the rest are counted).
WARN_NAMES = 10


class CheckpointWarning(UserWarning):
    """Part of a sweep checkpoint could not be used (a damaged or foreign chunk, a damaged
    manifest): that part is run again."""


def import_ray():
    """``ray``, or an ImportError that says what to install."""
    try:
        import ray
    except ImportError as e:
        raise ImportError(
            'engine="ray" needs Ray: pip install "warp-terrain[ray]" (or pip install "ray>=2.9")'
        ) from e
    return ray


def sweep_ray(
    scene: Scene,
    routes: Routes,
    *,
    steps: int | None = None,
    dt: float | None = None,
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
    interact: bool = False,
    sort: bool | None = None,
    progress: bool | Callable[[int], Any] = False,
    address: str | None = None,
    checkpoint_dir: str | Path | None = None,
    resume: bool = False,
    max_retries: int = 3,
    on_chunk: Callable[[int, SweepResult], Any] | None = None,
    _before_chunk: Callable[[int], Any] | None = None,
    options: SweepOptions | None = None,
) -> SweepResult:
    """:func:`warp_terrain.sweep` with the routes spread over Ray tasks; same result.

    Arguments as for :func:`warp_terrain.sweep`, except:

    Args:
        device: ``"cpu"``: every task takes ``num_cpus=workers`` on some node; ``"cuda"`` (or
            ``"cuda:N"``; the GPU is whichever Ray assigns): every task takes ``num_gpus=1``
            (and one CPU); ``None``: CUDA if the cluster has GPUs, else CPU.
        workers: CPU cores each CPU task reserves and runs as threads (default 1).
        chunk_routes: routes per task (default: about 4 tasks per CPU/GPU slot in the
            cluster, or the checkpoint's value on resume). Never changes a result.
        progress: as for ``sweep``, updated as chunks finish.
        address: the Ray cluster to connect to (``"auto"``, ``"HOST:6379"``,
            ``"ray://HOST:10001"``) when Ray is not initialised yet (else the current
            connection is used); ``None`` connects to ``RAY_ADDRESS`` or a cluster started on
            this machine with ``ray start``, else starts a local one. Every node needs the same
            warp-terrain installed.
        checkpoint_dir: write finished chunks to ``checkpoint_dir/chunks/`` (on the driver).
        resume: load the chunks finished in ``checkpoint_dir`` and run only the others. A
            checkpoint from a sweep with other parameters is refused (ValueError).
        max_retries: times a task is run again after its worker process died.
        interact: refused (ValueError, before Ray starts): interacting routes cannot be
            sharded into tasks.
        on_chunk: called on the driver as ``on_chunk(index, chunk_result)`` after each chunk
            that ran here was checkpointed (not for loaded ones).
        options: the sweep's options as one :class:`~warp_terrain.options.SweepOptions`
            (then leave the keyword options unset).

    Returns:
        :class:`SweepResult` in the routes' order; ``seconds`` is this call's wall time and
        ``extra`` holds ``engine``, ``chunks``, ``chunk_routes``, ``chunks_loaded`` and
        ``chunks_run``.
    """
    # every input checked before Ray starts or anything is written (the local engine's checks)
    check_scene(scene)
    if not isinstance(routes, Routes):
        raise TypeError(f"routes must be a warp_terrain.Routes, got {type(routes).__name__}")
    opts = sweep_options(options, steps=steps, dt=dt, seed=seed, record_every=record_every,
                         workers=workers, chunk_steps=chunk_steps, chunk_routes=chunk_routes,
                         samples=samples, tol=tol, hull_check=hull_check, hull_grid=hull_grid,
                         max_record_bytes=max_record_bytes, interact=interact,
                         sort=sort)  # fmt: skip
    opts.check_unsharded("on the Ray engine")
    ray = import_ray()
    opts.check_record_memory(len(routes))
    max_retries = int_option("max_retries", max_retries, 0, MAX_RETRIES)
    cpus = opts.workers or 1
    chunk_routes = opts.chunk_routes
    if device is not None:
        _device_kind(device, {})  # a bad name fails here, before Ray starts
    if resume and checkpoint_dir is None:
        raise ValueError("resume=True needs checkpoint_dir (the folder of an earlier sweep)")
    # what every task runs the local engine with (its own chunk size: the device's default)
    task_options = opts.replace(workers=cpus, chunk_routes=None)
    steps = opts.steps
    n = len(routes)

    ckpt = manifest = None
    if checkpoint_dir is not None:
        ckpt = check_output_dir(Path(checkpoint_dir) / CHUNK_DIR, "checkpoint_dir")
        remove_temporaries(ckpt)  # left by a writer that was killed mid-write
        core = _sweep_params(scene, routes, opts)
        manifest = _read_manifest(ckpt, resume)
        if manifest is not None:  # refused here, before any work, if another sweep's
            _check_params(manifest["params"], core, ckpt, resume)

    start_time = time.perf_counter()
    if not ray.is_initialized():
        ray.init(address=address)
    resources = ray.cluster_resources()
    kind = _device_kind(device, resources)
    if kind == "cuda" and resources.get("GPU", 0) < 1:
        raise ValueError(f"device={device!r} but the Ray cluster has no GPUs ({resources})")
    if kind == "cpu" and resources.get("CPU", 0) < cpus:
        raise ValueError(
            f"workers={cpus} CPU cores per task but the Ray cluster has "
            f"{resources.get('CPU', 0):g} CPUs"
        )

    if chunk_routes is None and resume and manifest is not None:
        chunk_routes = manifest["params"].get("chunk_routes")
    if chunk_routes is None:
        slots = resources.get("GPU", 1) if kind == "cuda" else resources.get("CPU", 1) // cpus
        chunk_routes = math.ceil(n / (CHUNKS_PER_SLOT * max(int(slots), 1)))
        chunk_routes = min(max(chunk_routes, 1), DEFAULT_CHUNK_ROUTES[kind])
    chunk_routes = int_option("chunk_routes", chunk_routes, 1, MAX_CHUNK_ROUTES)
    bounds = [(a, min(a + chunk_routes, n)) for a in range(0, n, chunk_routes)]

    done: dict[int, SweepResult] = {}
    sweep_id = None
    if ckpt is not None:
        params = dict(core, device_kind=kind, chunk_routes=chunk_routes, chunks=len(bounds))
        sweep_id = _digest_json(params)
        if resume and manifest is not None:
            _check_params(manifest["params"], params, ckpt, resume)
        else:  # a fresh checkpoint (on resume without one: keep the chunks, they may verify)
            _start_checkpoint(ckpt, params, sweep_id, keep_chunks=resume)
        if resume:
            done = _load_chunks(ckpt, sweep_id, routes, bounds, opts)
    loaded = len(done)

    bar, report = _progress(progress, n * int(steps))
    report(sum(steps * (b - a) for i, (a, b) in enumerate(bounds) if i in done))
    todo = [i for i in range(len(bounds)) if i not in done]
    pending: dict[Any, int] = {}
    try:
        if todo:
            scene_ref = ray.put(scene)
            task = _remote(ray).options(
                num_cpus=1 if kind == "cuda" else cpus,
                num_gpus=1 if kind == "cuda" else 0,
                max_retries=max_retries,
                retry_exceptions=False,
            )
            task_device = "cuda:0" if kind == "cuda" else "cpu"
            for i in todo:
                a, b = bounds[i]
                ref = task.remote([scene_ref], routes[a:b], task_device, task_options, i,
                                  _before_chunk)  # fmt: skip
                pending[ref] = i
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            more, _ = ray.wait(list(pending), num_returns=len(pending), timeout=0)
            for ref in dict.fromkeys(ready + more):
                i = pending.pop(ref)
                part = ray.get(ref)
                done[i] = part
                if ckpt is not None:
                    _save_chunk(ckpt, sweep_id, i, bounds[i], part)
                report(steps * len(part))
                if on_chunk is not None:
                    on_chunk(i, part)
    finally:
        for ref in pending:
            ray.cancel(ref, force=False)
        if bar is not None:
            bar.close()
    seconds = time.perf_counter() - start_time
    result = merge_results([done[i] for i in range(len(bounds))], seconds)
    result.extra.update(
        engine="ray",
        chunks=len(bounds),
        chunk_routes=chunk_routes,
        chunks_loaded=loaded,
        chunks_run=len(bounds) - loaded,
    )
    return result


# -- tasks -------------------------------------------------------------------------------------

_REMOTE = None
#: Per worker process: the last scene unpickled, by object-ref id (its BVH stays cached).
_SCENES: dict[str, Scene] = {}


def _remote(ray):
    global _REMOTE
    if _REMOTE is None:
        _REMOTE = ray.remote(_run_chunk)
    return _REMOTE


def _run_chunk(scene_box, routes, device, options, index, before):
    """One Ray task: the local engine on one chunk of routes."""
    import ray
    import warp as wp

    wp.config.log_level = wp.LOG_WARNING
    if before is not None:
        before(index)
    ref = scene_box[0]  # in a list so Ray hands over the ref, not a fresh copy every task
    key = ref.hex()
    scene = _SCENES.get(key)
    if scene is None:
        scene = ray.get(ref)
        _SCENES.clear()
        _SCENES[key] = scene

    return run_local(scene, routes, resolve_device(device), options)


def _device_kind(device: Any, resources: dict) -> str:
    if device is None:
        return "cuda" if resources.get("GPU", 0) >= 1 else "cpu"
    name = str(getattr(device, "alias", device))
    if name == "cpu":
        return "cpu"
    if name == "cuda" or name.startswith("cuda:"):
        return "cuda"
    raise ValueError(f'device must be "cpu", "cuda", "cuda:N" or None, got {device!r}')


# -- checkpoints -------------------------------------------------------------------------------


def _sweep_params(scene: Scene, routes: Routes, options: SweepOptions) -> dict:
    """Everything a chunk's numbers depend on but the chunking and the device kind (known only
    once Ray is up): compared before any work, so a changed parameter is named up front."""
    import warp as wp

    params = {
        "routes": len(routes),
        "steps": options.steps,
        "dt": options.dt,
        "seed": seed_value(options.seed),
        "record_every": options.record_every,
        **options.table_dict(as_kernels=True),
        "scene_sha256": scene_sha256(scene),
        "routes_sha256": _routes_digest(routes),
        "warp_terrain": __version__,
        "warp": wp.config.version,
    }
    for name in (*ROUTE_FIELDS, "waypoints", "waypoint_count"):
        a = getattr(routes, name)
        if a is None:
            value = None
        elif name in ROUTE_FIELDS and len(a) == 1:
            value = float(str(a[0]))  # a shared value: float32's shortest repr (unique)
            if math.isnan(value):  # a SPEC §13 field that is off: None (NaN != NaN)
                value = None
        else:
            value = "sha256:" + _array_digest(a)
        params[f"route {name}"] = value
    return params


def _array_digest(*arrays: np.ndarray) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def _digest_json(value: Any) -> str:
    return hashlib.sha256(json.dumps(value, sort_keys=True).encode()).hexdigest()


def _routes_digest(routes: Routes) -> str:
    h = hashlib.sha256()
    for name in (*ROUTE_FIELDS, "waypoints", "waypoint_count", "route_id"):
        a = getattr(routes, name)
        h.update(name.encode())
        if a is not None:
            h.update(str((a.dtype.str, a.shape)).encode())
            h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def _read_manifest(ckpt: Path, resume: bool) -> dict | None:
    """The folder's manifest, or ``None`` when it has none or a damaged one (a
    :class:`CheckpointWarning` says so). One of another checkpoint format is refused on resume
    and replaced otherwise."""
    path = ckpt / MANIFEST
    if not path.exists():
        return None
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
        if not isinstance(manifest, dict) or not isinstance(manifest.get("params"), dict):
            raise ValueError("not a JSON object with a 'params' object")
    except (OSError, ValueError) as e:
        what = "its chunks are checked one by one" if resume else "starting over"
        warnings.warn(
            f"checkpoint manifest {path} is damaged ({e}); {what}",
            CheckpointWarning,
            stacklevel=3,
        )
        return None
    if manifest.get("format") != CHECKPOINT_FORMAT:
        if resume:
            raise ValueError(
                f"cannot resume: {path} has checkpoint format {manifest.get('format')!r}, "
                f"this warp_terrain writes format {CHECKPOINT_FORMAT}; run without resume"
            )
        warnings.warn(
            f"{path} is a checkpoint of format {manifest.get('format')!r}, which this "
            f"warp_terrain cannot resume (format {CHECKPOINT_FORMAT}); starting over",
            CheckpointWarning,
            stacklevel=3,
        )
        return None
    return manifest


def _check_params(old: dict, new: dict, ckpt: Path, resume: bool) -> None:
    """Refuse a checkpoint written by a sweep with other parameters (those in ``new``),
    naming every one that differs."""
    diff = [k for k in new if old.get(k) != new[k]]
    if not diff:
        return
    what = "; ".join(f"{k}: checkpoint {old.get(k)!r}, now {new[k]!r}" for k in diff)
    if resume:
        raise ValueError(
            f"cannot resume the sweep checkpointed in {ckpt}: it was written by a sweep with "
            f"other parameters ({what}). Resume with the same scene, routes and parameters, "
            "or run without resume (--resume) to start over."
        )
    raise ValueError(
        f"{ckpt} holds the checkpoint of another sweep, with other parameters ({what}). "
        "Give this sweep another checkpoint folder (--out), resume that sweep with its own "
        f"parameters, or delete {ckpt} to start over."
    )


def _start_checkpoint(ckpt: Path, params: dict, sweep_id: str, keep_chunks: bool) -> None:
    """A fresh checkpoint: the manifest written (and, unless ``keep_chunks``, old chunks
    removed first, so a crash in between leaves no chunks beside a new manifest)."""
    if not keep_chunks:
        for old in ckpt.glob("chunk_*.npz"):
            old.unlink()
    manifest = {"format": CHECKPOINT_FORMAT, "sweep_id": sweep_id, "params": params}
    with atomic_path(ckpt / MANIFEST) as tmp:
        tmp.write_text(json.dumps(manifest, indent=1, sort_keys=True), encoding="utf-8")


def _chunk_path(ckpt: Path, index: int) -> Path:
    return ckpt / f"chunk_{index:05d}.npz"


def _chunk_arrays(part: SweepResult) -> dict[str, np.ndarray]:
    arrays = {k: getattr(part, k) for k in RESULT_COLUMNS}
    if part.trajectory is not None:
        t = part.trajectory
        arrays.update({f"traj_{k}": getattr(t, k) for k in TRAJ_FIELDS})
        arrays["traj_step"] = t.step
        arrays["traj_record_every"] = np.int64(t.record_every)
    return arrays


def _checksum(arrays: dict[str, np.ndarray]) -> str:
    h = hashlib.sha256()
    for name in sorted(arrays):
        a = np.asarray(arrays[name])
        h.update(name.encode())
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def _save_chunk(ckpt: Path, sweep_id: str, index: int, bounds, part: SweepResult) -> None:
    """Chunk ``index`` (routes [start, stop)) with its identity and checksum, atomically."""
    arrays = _chunk_arrays(part)
    identity = {
        "format": CHECKPOINT_FORMAT,
        "sweep_id": sweep_id,
        "index": index,
        "start": int(bounds[0]),
        "stop": int(bounds[1]),
        "meta": {"steps": part.steps, "dt": part.dt, "seed": part.seed, "device": part.device},
        "checksum": _checksum(arrays),
    }
    path = _chunk_path(ckpt, index)
    try:
        with atomic_path(path) as tmp, open(tmp, "wb") as f:
            np.savez(f, identity=np.array(json.dumps(identity)), **arrays)
    except OSError as e:
        raise type(e)(e.errno, f"cannot save checkpoint chunk {path}: {e.strerror or e}") from None


def _load_chunk(path: Path, sweep_id: str, index: int, route_ids, n_rec: int) -> SweepResult:
    """Chunk ``index`` if it proves to be this sweep's; ValueError saying why not otherwise."""
    try:
        with open(path, "rb") as f, np.load(f, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as e:  # BadZipFile, EOFError (zero bytes), OSError, a pickle, ...
        raise ValueError(f"is unreadable ({type(e).__name__}: {e})") from None
    try:
        identity = json.loads(str(arrays.pop("identity")))
        if not isinstance(identity, dict):
            raise ValueError
    except (KeyError, ValueError):
        raise ValueError("has no identity (not written by this warp_terrain)") from None
    if identity.get("sweep_id") != sweep_id:
        raise ValueError("belongs to another sweep")
    m = len(route_ids)
    start, stop = int(route_ids[0]), int(route_ids[-1])  # for the message only
    if identity.get("index") != index or identity.get("stop", 0) - identity.get("start", 0) != m:
        raise ValueError(f"holds another route range (expected {m} routes, ids {start}..{stop})")
    if identity.get("checksum") != _checksum(arrays):
        raise ValueError("does not match its checksum (damaged)")
    missing = [k for k in RESULT_COLUMNS if k not in arrays or len(arrays[k]) != m]
    if missing or not np.array_equal(arrays["route_id"], route_ids):
        raise ValueError(f"has other routes or columns ({missing or 'route_id'})")
    traj = None
    if n_rec:
        try:
            traj = Trajectory(
                record_every=int(arrays["traj_record_every"]),
                step=arrays["traj_step"],
                **{k: arrays[f"traj_{k}"] for k in TRAJ_FIELDS},
            )
        except KeyError:
            raise ValueError("has no trajectory") from None
        if any(getattr(traj, k).shape != (m, n_rec) for k in TRAJ_FIELDS):
            raise ValueError("has a trajectory of another shape")
    meta = identity.get("meta", {})
    return SweepResult(**{k: arrays[k] for k in RESULT_COLUMNS}, trajectory=traj, **meta)


def _load_chunks(ckpt: Path, sweep_id: str, routes: Routes, bounds, options: SweepOptions):
    """The finished chunks that prove to be this sweep's; every other chunk file is run again
    and one :class:`CheckpointWarning` names them (and why)."""
    n_rec = options.n_records
    done: dict[int, SweepResult] = {}
    bad: list[str] = []
    for i, (a, b) in enumerate(bounds):
        path = _chunk_path(ckpt, i)
        if not path.exists():
            continue
        try:
            done[i] = _load_chunk(path, sweep_id, i, routes.route_id[a:b], n_rec)
        except ValueError as e:
            bad.append(f"{path.name} {e}")
    if bad:
        names = "; ".join(bad[:WARN_NAMES]) + (
            f"; and {len(bad) - WARN_NAMES} more" if len(bad) > WARN_NAMES else ""
        )
        warnings.warn(
            f"{len(bad)} checkpoint chunk(s) in {ckpt} not loaded, run again: {names}",
            CheckpointWarning,
            stacklevel=3,
        )
    return done
