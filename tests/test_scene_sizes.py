"""Scene size checks before any long build or large allocation (#13 "No size checks before
long builds"): one vertex cap for every base, feature heights against the scene's extent."""

import time
import tracemalloc
import zipfile

import numpy as np
import pytest

from warp_terrain import Crater, Ridge, Scene
from warp_terrain.scene import limits
from warp_terrain.scene.feature_crater import _merge_overlapping

FLAT = dict(heights=np.zeros((21, 21)), cell=1.0, origin=(-10.0, -10.0))


def _refused_quickly(build, match: str, seconds: float = 5.0, peak_mb: float = 64.0) -> str:
    """``build()`` raises ValueError matching ``match`` within ``seconds``, having allocated
    less than ``peak_mb`` on the way."""
    tracemalloc.start()
    t = time.perf_counter()
    try:
        with pytest.raises(ValueError, match=match) as e:
            build()
        took = time.perf_counter() - t
        peak = tracemalloc.get_traced_memory()[1] / 2**20
    finally:
        tracemalloc.stop()
    assert took < seconds, took
    assert peak < peak_mb, peak
    return str(e.value)


def test_tiny_crater_radius():
    """Before: MemoryError (Unable to allocate 30.5 GiB)."""
    cr = Crater(cx=0.0, cz=0.0, radius=0.001, depth=0.0005)
    msg = _refused_quickly(lambda: Scene.from_heightmap(**FLAT, features=[cr]), "too large")
    assert "features[0] (crater radius 0.001 m" in msg and "MAX_VERTICES = 40,000,000" in msg
    assert "smaller crater_cells" in msg and "raise that limit" in msg


def test_huge_crater_cells(tmp_path):
    cr = Crater(cx=0.0, cz=0.0, radius=3.0, depth=1.0)
    build = lambda: Scene.from_heightmap(**FLAT, features=[cr], crater_cells=100_000)  # noqa: E731
    _refused_quickly(build, r"too large.*crater_cells = 100000")
    p = tmp_path / "s.toml"
    p.write_text(
        'crater_cells = 100000\n[terrain]\nkind = "flat"\nsize = [20.0, 20.0]\ncell = 1.0\n'
        '[[feature]]\nkind = "crater"\ncx = 10.0\ncz = 10.0\nradius = 3.0\ndepth = 1.0\n'
    )
    _refused_quickly(lambda: Scene.load(p), "too large")


def test_ten_thousand_craters():
    """Before: 90 s of patch merging, then MemoryError."""
    c = 10.0 + 20.0 * np.arange(100)
    craters = [
        Crater(cx=float(x), cz=float(z), radius=3.0, depth=0.8, rim_height=0.3, rim_width=0.8)
        for x in c
        for z in c
    ]
    h = np.zeros((1001, 1001))
    msg = _refused_quickly(
        lambda: Scene.from_heightmap(h, 2.0, (0.0, 0.0), craters), "too large", seconds=20
    )
    assert "10000 crater patch(es)" in msg


def test_patch_merge_matches_pairwise_merging():
    """The O(R log R) merge gives what merging the first overlapping pair, again and again,
    gave (the code before #13): same rectangles, same order."""

    def pairwise(rects):
        rects = [list(r) for r in rects]
        merged = True
        while merged:
            merged = False
            for i in range(len(rects)):
                for j in range(i + 1, len(rects)):
                    a, b = rects[i], rects[j]
                    if a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]:
                        rects[i] = [min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]),
                                    max(a[3], b[3]), a[4] + b[4]]  # fmt: skip
                        del rects[j]
                        merged = True
                        break
                if merged:
                    break
        return [(r[0], r[1], r[2], r[3], sorted(r[4])) for r in rects]

    rng = np.random.default_rng(0)
    for trial in range(40):
        n = int(rng.integers(1, 60))
        lo = rng.integers(0, 80, (n, 2))
        hi = lo + rng.integers(1, 12, (n, 2))
        rects = [[int(a), int(b), int(c), int(d), [k]] for k, (a, b, c, d) in
                 enumerate(np.column_stack([lo, hi]))]  # fmt: skip
        got = [(r[0], r[1], r[2], r[3], sorted(r[4])) for r in _merge_overlapping(rects)]
        assert got == pairwise(rects), trial


def test_large_heightmap_file_refused_before_reading(tmp_path, monkeypatch):
    """Before: a 7000 x 7000 heightmap was read whole (the cap held only for flat/noise).
    (Grids too large for a mesh make mesh-less scenes now, #16; the grid cap is lowered here
    so that a small file stands for one above it.)"""
    monkeypatch.setattr(limits, "MAX_GRID_VERTICES", 10_000_000)
    big = tmp_path / "big.npy"
    np.lib.format.open_memmap(big, mode="w+", dtype=np.float32, shape=(7000, 7000)).flush()
    p = tmp_path / "s.toml"
    p.write_text('[terrain]\nkind = "heightmap"\npath = "big.npy"\ncell = 1.0\n')
    msg = _refused_quickly(lambda: Scene.load(p), "too large", peak_mb=16)
    assert "49,000,000 vertices" in msg and "downsample" in msg
    # an .npz member: refused from its header (this one has no data at all)
    npz = tmp_path / "big.npz"
    with zipfile.ZipFile(npz, "w") as z, z.open("heights.npy", "w") as f:
        header = {"descr": "<f8", "fortran_order": False, "shape": (7000, 7000)}
        np.lib.format.write_array_header_1_0(f, header)
    p.write_text('[terrain]\nkind = "heightmap"\npath = "big.npz"\ncell = 1.0\n')
    _refused_quickly(lambda: Scene.load(p), "too large", peak_mb=16)


def test_one_cap_for_every_base(monkeypatch, tmp_path):
    Scene.load("flat_crater").export(tmp_path / "m.ply")
    monkeypatch.setattr(limits, "MAX_VERTICES", 1000)
    with pytest.raises(ValueError, match=r"17,450 vertices \(base mesh.*simplify"):
        Scene.load(tmp_path / "m.ply")
    # a height grid too large for a mesh is still a scene: the heightfield lookup alone (#16)
    np.save(tmp_path / "h.npy", np.zeros((40, 40)))
    grid = Scene.load(tmp_path / "h.npy", cell=1.0)
    assert not grid.has_mesh and grid.rays.startswith("heightfield")
    with pytest.raises(ValueError, match="has no triangle mesh.*MAX_VERTICES"):
        grid.vertices  # noqa: B018
    with pytest.raises(ValueError, match="has no triangle mesh"):
        grid.with_ray_backend("mesh")
    assert not Scene.from_heightmap(np.zeros((40, 40)), 1.0).has_mesh
    # the grid's own cap, before anything is allocated
    monkeypatch.setattr(limits, "MAX_GRID_VERTICES", 1000)
    with pytest.raises(ValueError, match="larger resample cell"):
        Scene.load(tmp_path / "m.ply", resample=0.5)
    with pytest.raises(ValueError, match="1,600 vertices.*MAX_GRID_VERTICES"):
        Scene.load(tmp_path / "h.npy", cell=1.0)
    with pytest.raises(ValueError, match="MAX_GRID_VERTICES"):
        Scene.from_heightmap(np.zeros((40, 40)), 1.0)


@pytest.mark.parametrize(
    "feature, match",
    [
        (Ridge(cx=0.0, cz=0.0, yaw_deg=0.0, top_length=2.0, top_width=1.0, height=1e20,
               side_run=1.0, end_run=1.0), r"height 1e\+20 m is more than the scene's extent \(20 m"),
        (Crater(cx=0.0, cz=0.0, radius=3.0, depth=500.0), "depth 500 m"),
        (Crater(cx=0.0, cz=0.0, radius=3.0, depth=1.0, rim_height=30.0, rim_width=1.0),
         "rim_height 30 m"),
        (Ridge(cx=0.0, cz=0.0, yaw_deg=0.0, top_length=2.0, top_width=1.0, height=1.0,
               side_run=1.0, end_run=1.0, y_base=1e9), r"outside \[-20, 20\] m"),
    ],
)  # fmt: skip
def test_absurd_feature_heights(feature, match, tmp_path):
    """Before: a ridge 1e20 m high was accepted and turned the flat ground around it into
    misses (the rays start above it, and float32 loses the ground)."""
    with pytest.raises(ValueError, match=match):
        Scene.from_heightmap(**FLAT, features=[feature])
    if isinstance(feature, Ridge):  # a mesh base checks the same
        flat = Scene.from_heightmap(**FLAT)
        with pytest.raises(ValueError, match=match):
            Scene.from_mesh(flat.vertices, flat.faces, [feature])
    ok = Ridge(cx=0.0, cz=0.0, yaw_deg=0.0, top_length=2.0, top_width=1.0, height=19.0,
               side_run=1.0, end_run=1.0)  # fmt: skip
    assert Scene.from_heightmap(**FLAT, features=[ok]).top == pytest.approx(20.0)


def test_heightfield_holes():
    h = np.zeros((21, 21))
    h[5:9, 5:9] = np.nan  # 4 x 4 nodata samples: 5 x 5 cells without triangles
    with pytest.raises(ValueError, match="NaN"):
        Scene.from_heightmap(h, 1.0)
    s = Scene.from_heightmap(h, 1.0, holes=True)
    assert len(s.vertices) == 21 * 21 - 16 and len(s.faces) == 2 * (20 * 20 - 25)
    with pytest.raises(ValueError, match="nodata"):
        Scene.from_heightmap(h, 1.0, features=[Crater(cx=10.0, cz=7.0, radius=2.0, depth=1.0)],
                             holes=True)  # fmt: skip
    with pytest.raises(ValueError, match="no grid cell"):
        Scene.from_heightmap(np.full((3, 3), np.nan), 1.0, holes=True)
