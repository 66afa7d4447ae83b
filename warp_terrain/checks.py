"""Memory and output checks shared by the API, the CLI and the Ray engine (the bounds of the
options are in :mod:`warp_terrain.options`).

Inputs too large for this machine's memory are refused before anything is built. Outputs are
checked writable before any work starts and written atomically (a temporary file beside the target, fsynced,
then renamed; removed again if anything fails), so a crash or a full disk never leaves a
truncated file under the final name.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np


def plain(value: Any) -> Any:
    """``value`` with NumPy scalars and arrays as Python numbers and lists (inside tuples and
    lists too), for messages: ``np.float32(nan)`` becomes ``nan``."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (tuple, list)):
        return type(value)(plain(v) for v in value)
    return value


def shown(value: Any) -> str:
    """How a message shows a value: its ``repr`` (strings quoted) with NumPy numbers plain
    (:func:`plain`): ``1.5``, ``nan``, ``(0.0, inf)``, ``'abc'``."""
    return repr(plain(value))


def record_from_table(cls: type, kind: str, table: dict) -> Any:
    """``cls(**table)`` for a scene file's table of ``kind`` (a feature or an object record):
    ValueError naming any unknown field (and the allowed ones) or the record's own refusal."""
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = set(table) - names
    if unknown:
        raise ValueError(f"unknown {kind} field(s) {sorted(unknown)}; allowed: {sorted(names)}")
    try:
        return cls(**table)
    except TypeError as e:
        raise ValueError(f"{kind}: {e}") from None


#: Host bytes a random vehicle costs from drawing to the written table (fleet, result, table).
BYTES_PER_VEHICLE = 256
#: Host bytes a route costs in a sweep (routes, kernel state, result columns), trajectory aside.
BYTES_PER_ROUTE = 320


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
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp made it 0600: give it an ordinary file's mode
        os.replace(tmp, path)
        fsync_path(path.parent)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _umask() -> int:
    """This process's umask: from /proc on Linux; elsewhere by setting it and back (there is
    no getter, and the flip is seen by files other threads create meanwhile)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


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
