"""``peer``: the CPU pipeline a user would otherwise write, against warp_terrain's evaluate.

Peer: Open3D ``RaycastingScene`` (all threads) casts the rays, numpy (vectorised) runs the
tables. A vectorised table cannot cast rays lazily per branch, so the peer casts the 4 corner
rays of every vehicle plus the 6 x K obstruction samples of every vehicle whose centre lies in
a feature's bounding box, then applies the settle rule (SPEC §4) to all vehicles. It skips the
ridge/crater case logic entirely, so its time is a *lower bound* on a full peer: the ratio
reported here flatters the peer. Records the median [s] and vehicles/s of each pipeline on
``vehicles`` random vehicles and warp_terrain's speed-up over the peer, per ``workers``
value. Needs Open3D (``pip install "warp-terrain[bench]"``); skipped without it.
"""

from __future__ import annotations

import numpy as np

from .suite import Skip


class Open3DPeer:
    def __init__(self, scene, samples: int = 16) -> None:
        import open3d as o3d

        self.o3d = o3d
        self.top = scene.top
        self.samples = samples
        self.rs = o3d.t.geometry.RaycastingScene()
        self.rs.add_triangles(
            o3d.core.Tensor(scene.vertices), o3d.core.Tensor(scene.faces.astype(np.uint32))
        )
        boxes = np.array([f.footprint_aabb() for f in scene.features]).reshape(-1, 4)
        self.boxes = boxes

    def rays(self, xz: np.ndarray) -> np.ndarray:
        n = len(xz)
        r = np.empty((n, 6), np.float32)
        r[:, 0], r[:, 1], r[:, 2] = xz[:, 0], self.top, xz[:, 1]
        r[:, 3:] = (0.0, -1.0, 0.0)
        t = self.rs.cast_rays(self.o3d.core.Tensor(r))["t_hit"].numpy()
        return np.where(np.isfinite(t), self.top - t, np.nan)

    def evaluate(self, f: dict[str, np.ndarray]) -> np.ndarray:
        from warp_terrain.fleet import corner_points

        p = corner_points(f["cx"], f["cz"], f["heading_deg"], f["length"], f["width"])
        g = self.rays(p.reshape(-1, 2)).reshape(-1, 4)
        # obstruction samples for vehicles near a feature (all 6 pairs x K)
        cx, cz = f["cx"][:, None], f["cz"][:, None]
        b = self.boxes
        near = ((cx >= b[:, 0]) & (cx <= b[:, 2]) & (cz >= b[:, 1]) & (cz <= b[:, 3])).any(1)
        if near.any():
            s = np.arange(1, self.samples + 1) / (self.samples + 1)
            pn = p[near]
            pairs = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
            pts = np.concatenate(
                [
                    pn[:, a, None] + s[None, :, None] * (pn[:, b_, None] - pn[:, a, None])
                    for a, b_ in pairs
                ],
                1,
            )
            self.rays(pts.reshape(-1, 2))
        # SPEC §4 settle, vectorised
        h = g.copy()
        high03 = g[:, 0] + g[:, 3] >= g[:, 1] + g[:, 2]
        keep1 = g[:, 1] >= g[:, 2]
        keep0 = g[:, 0] >= g[:, 3]
        m = high03 & keep1
        h[m, 2] = h[m, 0] + h[m, 3] - h[m, 1]
        m = high03 & ~keep1
        h[m, 1] = h[m, 0] + h[m, 3] - h[m, 2]
        m = ~high03 & keep0
        h[m, 3] = h[m, 1] + h[m, 2] - h[m, 0]
        m = ~high03 & ~keep0
        h[m, 0] = h[m, 1] + h[m, 2] - h[m, 3]
        return h


def defaults(device, quick: bool) -> dict:
    return {
        "scene": "proving_ground",
        "vehicles": 100_000 if quick else 1_000_000,
        "workers": [1, 2],
        "repeats": 3,
    }


def run(ctx) -> None:
    try:
        import open3d  # noqa: F401
    except ImportError as e:
        raise Skip('open3d not installed: pip install "warp-terrain[bench]"') from e
    import warp_terrain as wt
    from warp_terrain import bench

    p = ctx.params
    scene = wt.Scene.load(p["scene"])
    fleet = bench.random_fleet(scene, p["vehicles"])
    peer = Open3DPeer(scene)
    t_peer = bench.timed(lambda: peer.evaluate(fleet), "cpu", p["repeats"])
    label = "Open3D rays (all threads) + numpy settle (peer lower bound)"
    ctx.record(label, t_peer, "s")
    ctx.record(label, p["vehicles"] / t_peer, "vehicles/s")
    for w in ctx.workers():
        t = bench.timed(
            lambda w=w: wt.evaluate(scene, fleet, device="cpu", workers=w), "cpu", p["repeats"]
        )
        ctx.record("warp_terrain evaluate()", t, "s", workers=w)
        ctx.record("warp_terrain evaluate()", p["vehicles"] / t, "vehicles/s", workers=w)
        ctx.record("warp_terrain evaluate() over the peer", t_peer / t, "x", workers=w)
