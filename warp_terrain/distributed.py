"""Route sweeps spread over a Ray cluster (SPEC §10: same results in any number of processes).

``sweep_ray(scene, routes, steps=..., dt=...)`` (or ``sweep(..., engine="ray")``) cuts the
routes into chunks of ``chunk_routes`` and runs every chunk as one Ray task with the local
engine (:func:`warp_terrain.sweep` on one CPU core, or one GPU). The scene goes into the object
store once (``ray.put``; pickled without its device cache) and each worker process keeps the
last scene it unpickled, so its BVH is built once per worker, not once per chunk. The driver
merges the chunks in route order; since every random draw comes from (seed, route id, step),
the merged result equals the single-process one bit for bit on the same device kind.

Fault tolerance: a task whose worker dies is run again (``max_retries``). With
``checkpoint_dir`` the driver writes every finished chunk to ``DIR/chunks/chunk_NNNNN.npz``
(atomically) next to ``DIR/chunks/manifest.json``, which records the sweep's parameters and
fingerprints of the scene and routes; ``resume=True`` loads the finished chunks and runs only
the missing ones, and refuses a checkpoint written by a sweep with other parameters.

Ray is an optional dependency (``pip install "warp-terrain[ray]"``), imported only here.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .progress import progress_reporter as _progress
from .scene import Scene
from .sweep import (
    DEFAULT_CHUNK_ROUTES,
    DEFAULT_CHUNK_STEPS,
    DEFAULT_MAX_RECORD_BYTES,
    RESULT_COLUMNS,
    ROUTE_FIELDS,
    TRAJ_FIELDS,
    Routes,
    SweepResult,
    Trajectory,
    _count,
    _seed_value,
    merge_results,
)

#: Version of the checkpoint layout (manifest + chunk files).
CHECKPOINT_FORMAT = 1
CHUNK_DIR = "chunks"
MANIFEST = "manifest.json"
#: Chunks per task slot when ``chunk_routes`` is not given (load balance vs overhead).
CHUNKS_PER_SLOT = 4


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
    address: str | None = None,
    checkpoint_dir: str | Path | None = None,
    resume: bool = False,
    max_retries: int = 3,
    on_chunk: Callable[[int, SweepResult], Any] | None = None,
    _before_chunk: Callable[[int], Any] | None = None,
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
        on_chunk: called on the driver as ``on_chunk(index, chunk_result)`` after each chunk
            that ran here was checkpointed (not for loaded ones).

    Returns:
        :class:`SweepResult` in the routes' order; ``seconds`` is this call's wall time and
        ``extra`` holds ``engine``, ``chunks``, ``chunk_routes``, ``chunks_loaded`` and
        ``chunks_run``.
    """
    ray = import_ray()
    if not isinstance(routes, Routes):
        raise TypeError(f"routes must be a warp_terrain.Routes, got {type(routes).__name__}")
    if not isinstance(scene, Scene):
        raise TypeError(f"scene must be a warp_terrain.Scene, got {type(scene).__name__}")
    steps = _count("steps", steps)
    if isinstance(dt, bool) or not isinstance(dt, (int, float, np.floating)):
        raise TypeError(f"dt must be a number of seconds, got {dt!r}")
    _seed_value(seed)  # an integer; the tasks check the other options
    max_retries = _count("max_retries", max_retries)
    cpus = 1 if workers is None else _count("workers", workers, minimum=1)
    if resume and checkpoint_dir is None:
        raise ValueError("resume=True needs checkpoint_dir (the folder of an earlier sweep)")
    kwargs = dict(
        steps=steps,
        dt=dt,
        seed=seed,
        record_every=record_every,
        chunk_steps=chunk_steps,
        samples=samples,
        tol=tol,
        hull_check=hull_check,
        hull_grid=hull_grid,
        max_record_bytes=max_record_bytes,
    )
    n = len(routes)
    if n == 0:  # nothing to distribute
        from .sweep import sweep

        return sweep(scene, routes, device=device, workers=cpus, **kwargs)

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

    ckpt = None if checkpoint_dir is None else Path(checkpoint_dir) / CHUNK_DIR
    manifest = _read_manifest(ckpt) if (ckpt is not None and resume) else None
    if chunk_routes is None and manifest is not None:
        chunk_routes = manifest["params"].get("chunk_routes")
    if chunk_routes is None:
        slots = resources.get("GPU", 1) if kind == "cuda" else resources.get("CPU", 1) // cpus
        chunk_routes = math.ceil(n / (CHUNKS_PER_SLOT * max(int(slots), 1)))
        chunk_routes = min(max(chunk_routes, 1), DEFAULT_CHUNK_ROUTES[kind])
    chunk_routes = _count("chunk_routes", chunk_routes, minimum=1)
    bounds = [(a, min(a + chunk_routes, n)) for a in range(0, n, chunk_routes)]

    done: dict[int, SweepResult] = {}
    if ckpt is not None:
        params = _params(scene, routes, kind, chunk_routes, len(bounds), kwargs)
        if manifest is not None:
            _check_manifest(manifest, params, ckpt)
            done = _load_chunks(ckpt, routes, bounds, params)
        else:
            _start_checkpoint(ckpt, params)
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
                ref = task.remote(
                    [scene_ref], routes[a:b], task_device, cpus, kwargs, i, _before_chunk
                )
                pending[ref] = i
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            more, _ = ray.wait(list(pending), num_returns=len(pending), timeout=0)
            for ref in dict.fromkeys(ready + more):
                i = pending.pop(ref)
                part = ray.get(ref)
                done[i] = part
                if ckpt is not None:
                    _save_chunk(ckpt, i, part)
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


def _run_chunk(scene_box, routes, device, workers, kwargs, index, before):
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
    from .sweep import sweep

    return sweep(scene, routes, device=device, workers=workers, **kwargs)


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


def _params(scene: Scene, routes: Routes, kind: str, chunk_routes: int, chunks: int, kw) -> dict:
    """Everything a chunk's result depends on (chunk_steps and workers never change one)."""
    from . import __version__

    return {
        "routes": len(routes),
        "chunk_routes": chunk_routes,
        "chunks": chunks,
        "steps": int(kw["steps"]),
        "dt": float(kw["dt"]),
        "seed": _seed_value(kw["seed"]),
        "record_every": int(kw["record_every"]),
        "samples": int(kw["samples"]),
        "tol": float(kw["tol"]),
        "hull_check": bool(kw["hull_check"]),
        "hull_grid": int(kw["hull_grid"]) if kw["hull_check"] else 0,
        "device_kind": kind,
        "scene_sha256": _scene_digest(scene),
        "routes_sha256": _routes_digest(routes),
        "warp_terrain": __version__,
    }


def _scene_digest(scene: Scene) -> str:
    h = hashlib.sha256()
    for a in (scene.vertices, scene.faces):
        h.update(str((a.dtype.str, a.shape)).encode())
        h.update(np.ascontiguousarray(a).tobytes())
    h.update(repr(scene.features).encode())
    h.update(str(getattr(scene, "crater_cells", "")).encode())
    return h.hexdigest()


def _routes_digest(routes: Routes) -> str:
    h = hashlib.sha256()
    for name in (*ROUTE_FIELDS, "waypoints", "waypoint_count", "route_id"):
        a = getattr(routes, name)
        h.update(name.encode())
        if a is not None:
            h.update(str((a.dtype.str, a.shape)).encode())
            h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def _read_manifest(ckpt: Path) -> dict | None:
    path = ckpt / MANIFEST
    if not path.is_file():
        return None
    try:
        manifest = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise ValueError(f"cannot resume: {path} is unreadable ({e}); run without resume") from e
    if manifest.get("format") != CHECKPOINT_FORMAT or "params" not in manifest:
        raise ValueError(
            f"cannot resume: {path} has checkpoint format {manifest.get('format')!r}, "
            f"this warp_terrain writes format {CHECKPOINT_FORMAT}; run without resume"
        )
    return manifest


def _check_manifest(manifest: dict, params: dict, ckpt: Path) -> None:
    old = manifest["params"]
    diff = [k for k in params if old.get(k) != params[k]]
    if diff:
        what = "; ".join(f"{k}: checkpoint {old.get(k)!r}, now {params[k]!r}" for k in diff)
        raise ValueError(
            f"cannot resume the sweep checkpointed in {ckpt}: it was written by a sweep with "
            f"other parameters ({what}). Resume with the same scene, routes and parameters, "
            "or run without resume (--resume) to start over."
        )


def _start_checkpoint(ckpt: Path, params: dict) -> None:
    """A fresh checkpoint: old chunk files removed, the manifest written."""
    ckpt.mkdir(parents=True, exist_ok=True)
    for old in ckpt.glob("chunk_*.npz"):
        old.unlink()
    _atomic_write(ckpt / MANIFEST, json.dumps({"format": CHECKPOINT_FORMAT, "params": params}))


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _chunk_path(ckpt: Path, index: int) -> Path:
    return ckpt / f"chunk_{index:05d}.npz"


def _save_chunk(ckpt: Path, index: int, part: SweepResult) -> None:
    arrays = {k: getattr(part, k) for k in RESULT_COLUMNS}
    if part.trajectory is not None:
        t = part.trajectory
        arrays.update({f"traj_{k}": getattr(t, k) for k in TRAJ_FIELDS})
        arrays["traj_step"] = t.step
        arrays["traj_record_every"] = np.int64(t.record_every)
    meta = {"steps": part.steps, "dt": part.dt, "seed": part.seed, "device": part.device}
    arrays["meta"] = np.array(json.dumps(meta))
    path = _chunk_path(ckpt, index)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.npz")
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
    os.replace(tmp, path)


def _load_chunks(ckpt: Path, routes: Routes, bounds, params: dict) -> dict[int, SweepResult]:
    """Finished chunks of this sweep; a missing or damaged chunk file is simply run again."""
    done = {}
    for i, (a, b) in enumerate(bounds):
        path = _chunk_path(ckpt, i)
        if not path.is_file():
            continue
        try:
            with np.load(path, allow_pickle=False) as z:
                meta = json.loads(str(z["meta"]))
                traj = None
                if "traj_step" in z:
                    traj = Trajectory(
                        record_every=int(z["traj_record_every"]),
                        step=z["traj_step"],
                        **{k: z[f"traj_{k}"] for k in TRAJ_FIELDS},
                    )
                part = SweepResult(**{k: z[k] for k in RESULT_COLUMNS}, trajectory=traj, **meta)
        except (OSError, ValueError, KeyError):
            continue
        if not np.array_equal(part.route_id, routes.route_id[a:b]):
            continue
        if (traj is None) != (params["record_every"] == 0):
            continue
        done[i] = part
    return done
