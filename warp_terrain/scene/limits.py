"""The size limits of a scene (every base: flat, noise, heightmap, dem, mesh), checked from the
sizes alone before anything is allocated. Raise them here (``warp_terrain.scene.limits.
MAX_VERTICES = ...``) where the memory is there: the builders read them at call time.
"""

from __future__ import annotations

#: Most vertices a built scene mesh may have (grid + crater patches + ridge frusta), for every
#: base (flat, noise, heightmap, dem, mesh); checked from the sizes alone, before anything is
#: allocated. Building takes about 100 bytes of host memory a vertex; raise it if you have that.
MAX_VERTICES = 40_000_000


#: Most grid vertices a heightfield scene may have when its mesh is not built (a scene whose
#: mesh would exceed :data:`MAX_VERTICES` answers rays from its grid alone, #16): a 16385 x
#: 16385 DEM fits. The grid is held as float64 on the host and float32 on each device (12
#: bytes a vertex, ~20 more while it is checked); the kernels index it with int32.
MAX_GRID_VERTICES = 300_000_000


#: Bytes of host memory a vertex costs while a scene is built (float64 + float32 vertices,
#: int64 + int32 faces, the BVH), for the size messages.
BUILD_BYTES_PER_VERTEX = 100


def check_vertex_count(where: str, count: int, detail: str, advice: str) -> None:
    """ValueError when a mesh of ``count`` vertices would exceed :data:`MAX_VERTICES`.

    ``detail`` says where the vertices come from, ``advice`` how to make fewer.
    """
    if count > MAX_VERTICES:
        gib = count * BUILD_BYTES_PER_VERTEX / 2**30
        raise ValueError(
            f"{where}: scene too large: the mesh would have {count:,} vertices ({detail}), "
            f"more than warp_terrain.scene.limits.MAX_VERTICES = {MAX_VERTICES:,} (building it "
            f"would take about {gib:,.1f} GiB); {advice}, or raise that limit if the memory is "
            "there"
        )
