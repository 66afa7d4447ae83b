"""The bundled scenes' meshes are pinned by sha256 (#22: the scene/ package is structure only).

The digests were computed on main (df0f5dc) before the scene package split terrain.py, so a
refactor of the builders that moves one vertex by one float32 ulp, or reorders one triangle,
fails here.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from warp_terrain import Scene

#: sha256 of ``vertices (float32) bytes + faces (int32) bytes`` of each bundled scene, main df0f5dc.
PINNED = {
    "flat_crater": "7fc2d23f0607ee9c21b60f100b32db5b352d6ee38bf7475c336303bc36c5d52f",
    "flat_ridge": "cca25a1a24184a95ece1c8ffa28297576aa10f03068f7b143f80336a64975151",
    "proving_ground": "305b7b724698f5fcf3bcb348b97cc80fc6bfa5716b52e9ddec0777dccfd90ede",
    "ridge_and_crater": "475a6bb59c939914851877b893fe6a44e7d3efe7ac8ba87239603ed4a8f59e6c",
}


def mesh_digest(scene: Scene) -> str:
    """sha256 hex of the scene's float32 local vertices then its int32 faces, C order."""
    v = np.ascontiguousarray(scene.vertices, np.float32)
    f = np.ascontiguousarray(scene.faces, np.int32)
    return hashlib.sha256(v.tobytes() + f.tobytes()).hexdigest()


@pytest.mark.parametrize("name", sorted(PINNED))
def test_bundled_scene_mesh_is_unchanged(name):
    assert mesh_digest(Scene.load(name)) == PINNED[name]
