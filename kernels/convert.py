"""Element-wise conversions on the device: a column of any numeric dtype to float32, scaled.

``evaluate_device`` uses it to take fleet columns as float64 (or integers) and the SPEC §9
limits in degrees without host copies; ``scale`` is a float32, so ``x * scale`` rounds the same
as the host path's float32 NumPy product.
"""

from typing import Any

import warp as wp

wp.set_module_options({"enable_backward": False})


@wp.kernel
def scale_to_float32_kernel(
    src: wp.array(dtype=Any),
    scale: float,
    # Out:
    dst: wp.array(dtype=float),
):
    """``dst[i] = float32(src[i]) * scale``."""
    i = wp.tid()
    dst[i] = float(src[i]) * scale
