"""warp_terrain: GPU-parallel batch terrain matching for tracked vehicles on NVIDIA Warp."""

from .enums import Branch, Flags, Status
from .features import Crater, Ridge
from .scene import Scene

__version__ = "0.1.0"

__all__ = ["Branch", "Crater", "Flags", "Ridge", "Scene", "Status", "__version__"]
