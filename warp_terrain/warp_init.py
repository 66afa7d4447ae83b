"""Warp's start, quiet by default (the API and the CLI alike).

Warp prints a banner when it initialises, a line for every kernel module it loads, and, from
C on a machine without an NVIDIA driver, "Warp CUDA warning: Could not find or load the NVIDIA
CUDA driver". warp_terrain shows none of them unless asked: :func:`configure` (run when
``warp_terrain`` is imported) lowers Warp's log level to warnings, and :func:`init` (run by
every entry point before Warp's first device call) initialises Warp with the C-level stderr
silenced. Set the environment variable ``WARP_TERRAIN_VERBOSE=1`` (the CLI: ``--verbose``) to
see them all. A log level set on ``wp.config`` before importing warp_terrain is kept.
"""

from __future__ import annotations

import os
import sys

import warp as wp

#: Environment variable: set to 1 (true, yes, on) for Warp's banner, module-load lines and
#: CUDA driver warning.
VERBOSE_ENV = "WARP_TERRAIN_VERBOSE"


def verbose_requested() -> bool:
    """Whether :data:`VERBOSE_ENV` asks for Warp's messages."""
    return os.environ.get(VERBOSE_ENV, "").strip().lower() in ("1", "true", "yes", "on")


def initialized() -> bool:
    """Whether Warp's runtime is up (``wp.init`` has run)."""
    from warp._src import context

    return getattr(context, "runtime", None) is not None


def configure(verbose: bool | None = None) -> None:
    """Warp's log level: info (banner, module loads) when ``verbose`` (``None``: as
    :data:`VERBOSE_ENV` says), else warnings only, unless the caller changed it from Warp's
    default (info) already."""
    verbose = verbose_requested() if verbose is None else verbose
    if verbose:
        wp.config.log_level = min(wp.config.log_level, wp.LOG_INFO)
    elif wp.config.log_level == wp.LOG_INFO and not initialized():
        wp.config.log_level = wp.LOG_WARNING


def cuda_driver_present() -> bool:
    """Whether the NVIDIA driver's library loads here (``libcuda.so.1`` / ``nvcuda.dll``)."""
    import ctypes

    try:
        ctypes.CDLL("nvcuda.dll" if sys.platform == "win32" else "libcuda.so.1")
    except OSError:
        return False
    return True


def init(verbose: bool | None = None) -> None:
    """Initialise Warp once; unless ``verbose`` (``None``: :data:`VERBOSE_ENV`), without the
    CUDA driver warning of machines without a GPU (a C-level write to stderr, silenced for
    the call). Where a driver is present nothing is silenced: what Warp says about it then
    (an old driver, a failed context) matters. A no-op once Warp is initialised."""
    if initialized():
        return
    verbose = verbose_requested() if verbose is None else verbose
    configure(verbose)
    if verbose or cuda_driver_present():
        wp.init()
        return
    sys.stderr.flush()
    saved = os.dup(2)  # C's stderr, whatever sys.stderr is
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 2)
            try:
                wp.init()
            finally:
                os.dup2(saved, 2)
    finally:
        os.close(saved)


configure()  # on import: before anything else in warp_terrain touches Warp
