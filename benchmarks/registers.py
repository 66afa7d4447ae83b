"""``registers``: registers and local memory / stack of every CUDA kernel of the project.

On a CUDA device: the modules are loaded there and the CUDA driver reports each kernel's
registers, local bytes and most threads a block (``cuFuncGetAttribute``). Otherwise, without a
GPU: the modules are compiled ahead of time to PTX for ``sm_<arch>`` with Warp's NVRTC
(``wp.compile_aot_module``) and the local ``ptxas -v`` reports registers and stack bytes (it
agreed with an H100's driver within 2 registers); skipped when ``ptxas`` is not on PATH.
Registers bound occupancy: at 65,536 a SM, a 156-register kernel keeps at most 12 warps
resident against 28 for a 72-register one.
"""

from __future__ import annotations

import ctypes
import glob
import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

from .suite import Skip

MODULES = (
    "warp_terrain.kernels.evaluate",
    "warp_terrain.kernels.pipeline",
    "warp_terrain.kernels.rays",
    "warp_terrain.kernels.sweep",
    "benchmarks.breakdown",
)


def defaults(device, quick: bool) -> dict:
    return {"arch": 90}


def run(ctx) -> None:
    import importlib

    import warp as wp

    for name in MODULES:
        module = importlib.import_module(name)
        short = name.rsplit(".", 1)[-1]
        if ctx.device.is_cuda:
            wp.load_module(module, device=ctx.device)
            for row in driver_kernel_resources(name, ctx.device):
                kernel = f"{short}: {row['kernel']}"
                ctx.record(kernel, row["registers"], "registers", method="driver")
                ctx.record(kernel, row["local_bytes"], "local bytes", method="driver")
                ctx.record(kernel, row["max_threads_per_block"], "threads a block (max)",
                           method="driver")  # fmt: skip
        else:
            ptxas = shutil.which("ptxas")
            if ptxas is None:
                raise Skip("no CUDA device and no ptxas on PATH (install a CUDA toolkit)")
            arch = ctx.params["arch"]
            with tempfile.TemporaryDirectory() as out:
                files = wp.compile_aot_module(module, arch=arch, module_dir=out, use_ptx=True)
                for ptx in (Path(f) for f in files if str(f).endswith(".ptx")):
                    labels = kernel_labels(name)
                    for kernel, regs, stack in ptxas_report(ptx, arch, ptxas, labels):
                        label = f"{short}: {kernel}"
                        ctx.record(label, regs, "registers", method="ptxas")
                        ctx.record(label, stack, "stack bytes", method="ptxas")


def driver_kernel_resources(module_name: str, device) -> list[dict]:
    """Registers / local bytes / most threads a block of every forward kernel of a module loaded
    on ``device``, from the CUDA driver, read from the module's cached CUBIN or PTX."""
    import warp as wp

    cu = ctypes.CDLL("libcuda.so.1")
    cu.cuCtxSetCurrent(ctypes.c_void_p(device.context))
    labels = kernel_labels(module_name)
    module = wp.get_module(module_name)
    ident = module.get_module_identifier() if hasattr(module, "get_module_identifier") else None
    folder = ident if ident else f"wp_{module_name}_*"
    pattern = os.path.join(wp.config.kernel_cache_dir, folder, "*")
    files = [f for f in glob.glob(pattern) if f.endswith((".cubin", ".ptx"))]
    rows = []
    for path in sorted(files, key=os.path.getmtime)[-1:]:
        data = Path(path).read_bytes()
        names = sorted(set(re.findall(rb"(\w+_cuda_kernel_forward)", data)))
        mod = ctypes.c_void_p()
        rc = cu.cuModuleLoadData(ctypes.byref(mod), ctypes.c_char_p(data + b"\0"))
        if rc != 0:
            raise RuntimeError(f"cuModuleLoadData({path}) returned {rc}")
        for name in names:
            fn = ctypes.c_void_p()
            if cu.cuModuleGetFunction(ctypes.byref(fn), mod, name) != 0:
                continue
            mangled = name.decode().removesuffix("_cuda_kernel_forward")
            row = {"kernel": labels.get(mangled, re.sub(r"_[0-9a-f]+$", "", mangled))}
            for attr, key in ((4, "registers"), (3, "local_bytes"), (0, "max_threads_per_block")):
                v = ctypes.c_int()
                cu.cuFuncGetAttribute(ctypes.byref(v), attr, fn)
                row[key] = v.value
            rows.append(row)
    return rows


def kernel_labels(module_name: str) -> dict[str, str]:
    """Each overload of a generic kernel of the (hashed) module: its mangled name -> the
    kernel's name with its generic arguments' types (``sweep_kernel[levels=NoLevels]``), so
    two compiled variants of one kernel are told apart."""
    import warp as wp

    labels = {}
    for kernel in wp.get_module(module_name).kernels.values():
        generic = [a.label for a in kernel.adj.args if kernel.is_generic and a.type is Any]
        for overload in getattr(kernel, "overloads", {}).values():
            types = {a.label: getattr(a.type, "key", a.type) for a in overload.adj.args}
            given = ", ".join(f"{g}={types[g]}" for g in generic)
            labels[overload.get_mangled_name()] = f"{kernel.key}[{given}]"
    return labels


def ptxas_report(
    ptx: Path, arch: int, ptxas: str, labels: dict[str, str] | None = None
) -> list[tuple[str, int, int]]:
    """(kernel, registers, stack bytes) for every forward kernel in ``ptx`` (named by
    ``labels``, :func:`kernel_labels`, where it holds the kernel's mangled name)."""
    labels = labels or {}
    text = ptx.read_bytes().replace(b"\0", b"").decode()
    version = subprocess.run([ptxas, "--version"], capture_output=True, text=True).stdout
    major = re.search(r"release (\d+)\.", version)
    if major and int(major.group(1)) <= 13:  # ptxas 13.0 reads PTX ISA <= 9.0
        text = re.sub(r"^\.version 9\.\d+", ".version 9.0", text, flags=re.M)
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "module.ptx"
        src.write_text(text)
        log = subprocess.run(
            [ptxas, f"-arch=sm_{arch}", "-v", "-o", "/dev/null", str(src)],
            capture_output=True,
            text=True,
        ).stderr
    rows, name = [], None
    for line in log.splitlines():
        entry = re.search(
            r"Compiling entry function '((\w+?)_[0-9a-f]+)_cuda_kernel_forward'", line
        )
        if entry:
            name = labels.get(entry.group(1), entry.group(2))
        used = re.search(r"Used (\d+) registers.*?(\d+) bytes cumulative stack", line)
        if not used:
            used = re.search(r"Used (\d+) registers()", line)
        if used and name:
            rows.append((name, int(used.group(1)), int(used.group(2) or 0)))
            name = None
    return rows
