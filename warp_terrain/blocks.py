"""Threads a block of every CUDA launch that matters for speed, in one place (#21).

``BLOCK_DIM[name]`` is read at each launch through :func:`block_dim`, so ``benchmarks tune``
can sweep it. On the CPU a launch gets ``None`` (Warp's own: a block size there would only
compile the module once more). Warp compiles a module once per block size it is launched
with, so a value other than Warp's default (256) costs one more compile of that module per
device. The kernels' registers bound the block: a kernel using ~250 registers a thread cannot
launch more than 256 threads a block (65,536 registers an SM).

Values and the table they were chosen from: docs/notes.md, "Block sizes".
"""

from __future__ import annotations

#: Kernel (by its role) -> threads a block on CUDA.
BLOCK_DIM: dict[str, int] = {
    "evaluate": 256,  # kernels/evaluate.py evaluate_kernel (the one-kernel schedule)
    "corner_rays": 256,  # kernels/pipeline.py pass 1
    "ordinary": 256,  # pass 2
    "sample_rays": 256,  # pass 3
    "special": 256,  # pass 4
    "rays": 256,  # kernels/rays.py ray_heights_kernel
    "sweep": 256,  # kernels/sweep.py sweep_kernel
}


def block_dim(name: str, device) -> int | None:
    """Threads a block for kernel role ``name`` on ``device`` (``None`` on the CPU)."""
    return BLOCK_DIM[name] if device.is_cuda else None
