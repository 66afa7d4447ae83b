"""Registers and stack of every CUDA kernel, without a GPU: Warp's NVRTC + a local ``ptxas``.

    python -m benchmarks.kernel_resources [--arch 90]

Compiles the kernel modules ahead of time to PTX (``wp.compile_aot_module``), then runs
``ptxas -v`` on each (the PTX ``.version`` line is lowered to what the local ptxas accepts).
Registers bound occupancy: at 65,536 registers per SM, a 156-register kernel keeps at most
12 warps resident against 28 for a 72-register one. Needs ``ptxas`` on PATH (CUDA toolkit).
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import warp as wp

MODULES = (
    "warp_terrain.kernels.evaluate",
    "warp_terrain.kernels.pipeline",
    "warp_terrain.kernels.rays",
    "warp_terrain.kernels.sweep",
)


def ptxas_report(ptx: Path, arch: int, ptxas: str) -> list[tuple[str, int, int]]:
    """(kernel, registers, stack bytes) for every forward kernel in ``ptx``."""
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
        entry = re.search(r"Compiling entry function '(\w+?)_[0-9a-f]+_cuda_kernel_forward'", line)
        if entry:
            name = entry.group(1)
        used = re.search(r"Used (\d+) registers.*?(\d+) bytes cumulative stack", line)
        if not used:
            used = re.search(r"Used (\d+) registers()", line)
        if used and name:
            rows.append((name, int(used.group(1)), int(used.group(2) or 0)))
            name = None
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--arch", type=int, default=90)
    a = ap.parse_args(argv)
    ptxas = shutil.which("ptxas")
    if ptxas is None:
        print("ptxas not found on PATH (install a CUDA toolkit)", file=sys.stderr)
        return 1
    wp.config.log_level = wp.LOG_WARNING
    print("| module | kernel | registers | stack [B] |\n|---|---|---|---|")
    with tempfile.TemporaryDirectory() as out:
        for name in MODULES:
            module = __import__(name, fromlist=["_"])
            files = wp.compile_aot_module(module, arch=a.arch, module_dir=out, use_ptx=True)
            for ptx in (Path(f) for f in files if str(f).endswith(".ptx")):
                for kernel, regs, stack in ptxas_report(ptx, a.arch, ptxas):
                    print(f"| {name.rsplit('.', 1)[-1]} | {kernel} | {regs} | {stack} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
