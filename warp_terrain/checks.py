"""Bounds of integer options and output checks shared by the API, the CLI and the Ray engine.

Warp's ``int`` is int32: an integer option larger than its bound here would wrap inside a kernel
(``samples=2**31`` became 0 obstruction samples), so every one is checked against the bound
below before anything runs, and the message names the bound. Outputs are checked writable
before any work starts and written atomically (a temporary file beside the target, fsynced,
then renamed; removed again if anything fails), so a crash or a full disk never leaves a
truncated file under the final name.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

#: K, obstruction samples per corner pair (4 K rays a flagged vehicle).
MAX_SAMPLES = 4096
#: Side of the SPEC §9 hull lattice (hull_grid² rays a vehicle).
MAX_HULL_GRID = 64
#: Steps of a sweep, and steps per launch: the kernel's step counter is int32 and
#: ``step + chunk_steps`` must not wrap.
MAX_STEPS = 2**30
#: Routes of a sweep (route ids are int32, 0 .. 2**31 - 1).
MAX_ROUTES = 2**31
#: Routes per launch or Ray task (a launch has at most 2**31 - 1 threads).
MAX_CHUNK_ROUTES = 2**31 - 1
#: Vehicles per evaluate launch (``chunk_size``): the corner pass runs 4 threads a vehicle.
MAX_CHUNK_VEHICLES = 2**29
#: Vehicles of a random fleet (``--random``), rays of ``bench``.
MAX_VEHICLES = 2**31 - 1
#: CPU worker threads (``workers``).
MAX_WORKERS = 1024
#: Ray task retries.
MAX_RETRIES = 1000
#: Host bytes a random vehicle costs from drawing to the written table (fleet, result, table).
BYTES_PER_VEHICLE = 256
#: Host bytes a route costs in a sweep (routes, kernel state, result columns), trajectory aside.
BYTES_PER_ROUTE = 320


def int_option(name: str, value: Any, minimum: int = 0, maximum: int | None = None) -> int:
    """``value`` as an int in [minimum, maximum]: TypeError if it is not an integer (a bool is
    not), ValueError naming the bound if it is outside."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise TypeError(f"{name} must be an integer, got {value!r}")
    value = int(value)
    if value < minimum or (maximum is not None and value > maximum):
        bound = f"[{minimum:,}, {maximum:,}]" if maximum is not None else f">= {minimum:,}"
        raise ValueError(f"{name} must be an integer in {bound}, got {value:,}")
    return value


def bool_option(name: str, value: Any, none_ok: bool = False) -> bool | None:
    """``value`` as a bool (``None`` passes when ``none_ok``); TypeError for anything else."""
    if value is None and none_ok:
        return None
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(
            f"{name} must be True or False{' or None' if none_ok else ''}, got {value!r}"
        )
    return bool(value)


def physical_memory() -> int | None:
    """This machine's physical memory [bytes], or ``None`` where the OS does not say."""
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def check_memory(what: str, nbytes: int, hint: str) -> None:
    """ValueError when ``what`` needs more than this machine's physical memory."""
    total = physical_memory()
    if total is not None and nbytes > total:
        raise ValueError(
            f"{what} need about {nbytes / 2**30:,.1f} GiB of host memory, more than this "
            f"machine's {total / 2**30:,.1f} GiB; {hint}"
        )


def check_output_dir(path: str | os.PathLike, what: str) -> Path:
    """Create folder ``path`` if needed and prove it writable (a probe file); an OSError
    naming ``what`` (e.g. ``--out``) otherwise. Returns the path."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise NotADirectoryError(f"{what} {path} exists and is not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".warp_terrain_probe.", dir=path)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise type(e)(e.errno, f"{what} {path} is not writable: {e.strerror or e}") from None
    return path


def check_output_file(path: str | os.PathLike, what: str) -> Path:
    """:func:`check_output_dir` for the folder of file ``path``, which must not be a folder."""
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{what} {path} is a folder, not a file")
    check_output_dir(path.parent, f"{what} folder")
    return path


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Write ``path`` all at once: yields a temporary path in the same folder to write; on
    leaving, that file is fsynced and renamed to ``path`` (and the folder fsynced), so a
    reader or a crash sees the old file or the whole new one. On an exception the temporary
    file is removed and the target left as it was."""
    path = Path(path)
    fd, name = tempfile.mkstemp(
        prefix=f".{path.name}.", suffix=".tmp" + path.suffix, dir=path.parent
    )
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        fsync_path(tmp)
        os.replace(tmp, path)
        fsync_path(path.parent)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def fsync_path(path: str | os.PathLike) -> None:
    """fsync a file or a folder (a folder: so a rename in it is on disk)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    except OSError:  # some file systems refuse fsync on folders: nothing more to do there
        if not os.path.isdir(path):
            raise
    finally:
        os.close(fd)


def remove_temporaries(folder: str | os.PathLike) -> int:
    """Remove the temporary files :func:`atomic_path` leaves when its process is killed
    mid-write (``.NAME.XXXX.tmp*``); returns how many."""
    removed = 0
    for tmp in Path(folder).glob(".*.tmp*"):
        with contextlib.suppress(OSError):
            tmp.unlink()
            removed += 1
    return removed
