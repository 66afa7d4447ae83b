"""The CPU pipeline a user would otherwise write, against warp_terrain's CPU evaluate.

Peer: Open3D ``RaycastingScene`` (all threads) casts the rays, numpy (vectorised) runs the
tables. A vectorised table cannot cast rays lazily per branch, so the peer casts the 4 corner
rays of every vehicle plus the 6 x K obstruction samples of every vehicle whose centre lies in
a feature's bounding box, then applies the settle rule (SPEC §4) to all vehicles. It skips the
ridge/crater case logic entirely, so its time is a *lower bound* on a full peer: the ratio
reported here flatters the peer.

    python benchmarks/peer_cpu.py --vehicles 1000000 [--scene proving_ground]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import warp as wp

import warp_terrain as wt
from warp_terrain import bench
from warp_terrain.fleet import corner_points


class Open3DPeer:
    def __init__(self, scene: wt.Scene, samples: int = 16) -> None:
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


def median_time(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="proving_ground")
    ap.add_argument("--vehicles", type=int, default=1_000_000)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args(argv)
    wp.config.log_level = wp.LOG_WARNING
    scene = wt.Scene.load(a.scene)
    fleet = bench.random_fleet(scene, a.vehicles)
    peer = Open3DPeer(scene)
    t_peer = median_time(lambda: peer.evaluate(fleet), a.repeats)
    rows = []
    for workers in (1, 2):
        t = median_time(
            lambda w=workers: wt.evaluate(scene, fleet, device="cpu", workers=w), a.repeats
        )
        rows.append((workers, t))
    print(
        f"| pipeline ({a.vehicles:,} random vehicles on {a.scene}, CPU) | median [s] | "
        "vehicles/s | warp_terrain / peer |"
    )
    print("|---|---|---|---|")
    print(
        f"| Open3D rays (all threads) + numpy settle (peer lower bound) | {t_peer:.3f} | "
        f"{a.vehicles / t_peer:.3g} | 1 |"
    )
    for workers, t in rows:
        print(
            f"| warp_terrain evaluate, workers={workers} | {t:.3f} | {a.vehicles / t:.3g} | "
            f"{t_peer / t:.2f} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
