"""Issue #13: property-based fuzzing (hypothesis) of what users hand in: fleets, options, CSV
fleet files and small scene files. Every input either gives a clear ValueError/TypeError or a
well-formed answer that does not depend on the batch; nothing crashes, hangs or wraps.

Bounded to run in a few seconds (``max_examples``); ``deadline=None`` because the first example
of each test loads kernels.
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, event, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import warp_terrain as wt  # noqa: E402
from warp_terrain.fleet import FLEET_FIELDS, LIMIT_FIELDS, read_fleet_table  # noqa: E402
from warp_terrain.options import (  # noqa: E402
    MAX_CHUNK_VEHICLES,
    MAX_HULL_GRID,
    MAX_SAMPLES,
    SweepOptions,
)

FAST = settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
EXPECTED = (ValueError, TypeError)


@pytest.fixture(scope="module")
def scene() -> wt.Scene:
    return wt.Scene.load("ridge_and_crater")


# -- fleets ------------------------------------------------------------------------------------

odd_numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=32),
    st.floats(min_value=-1e30, max_value=1e30),
    st.integers(min_value=-(2**40), max_value=2**40),
)
odd_values = st.one_of(
    odd_numbers,
    st.lists(odd_numbers, min_size=0, max_size=5),
    st.sampled_from(["north", None, True, [1.0, "x"], [[1.0, 2.0]], {"a": 1}]),
)
valid = {
    "cx": st.floats(-40, 40),
    "cz": st.floats(-40, 40),
    "heading_deg": st.floats(-720, 720),
    "length": st.floats(0.5, 12),
    "width": st.floats(0.5, 6),
    "clearance": st.floats(0, 2),
    "max_pitch_deg": st.one_of(st.floats(1, 89), st.just(math.inf)),
    "max_roll_deg": st.one_of(st.floats(1, 89), st.just(math.inf)),
}


@st.composite
def fleets(draw):
    """Mostly valid fleets of 1-6 vehicles (scalar or per-vehicle columns), some with one odd
    column, a missing or an unknown one."""
    n = draw(st.integers(1, 6))
    cols = {}
    for name in FLEET_FIELDS + LIMIT_FIELDS:
        if name in LIMIT_FIELDS and draw(st.booleans()):
            continue
        if draw(st.booleans()):
            cols[name] = draw(valid[name])
        else:
            cols[name] = draw(st.lists(valid[name], min_size=n, max_size=n))
    mutation = draw(st.sampled_from(["none"] * 3 + ["odd", "drop", "extra"]))
    if mutation == "odd":
        cols[draw(st.sampled_from(sorted(cols)))] = draw(odd_values)
    elif mutation == "drop":
        cols.pop(draw(st.sampled_from(FLEET_FIELDS)))
    elif mutation == "extra":
        cols["speed"] = 1.0
    return cols


@FAST
@given(fleet=fleets())
def test_fuzz_fleets(scene, fleet):
    try:
        result = wt.evaluate(scene, fleet, device="cpu", workers=1)
    except EXPECTED as e:
        assert str(e) and "np." not in str(e), e  # a message naming the problem, plain numbers
        event("refused")
        return
    event("evaluated")
    n = len(result)
    assert result.heights.shape == (n, 4) and n >= 1
    assert set(np.unique(result.status)) <= {int(s) for s in wt.Status}
    ok = result.status == wt.Status.OK
    assert np.isfinite(result.heights[ok]).all() and np.isfinite(result.pitch[ok]).all()
    # no silently wrong answer: each vehicle alone gets what it got in the batch
    cols = wt.Fleet.from_any(fleet).to_dict()
    i = n - 1
    alone = wt.evaluate(scene, {k: v[i : i + 1] for k, v in cols.items()}, device="cpu")
    np.testing.assert_array_equal(alone.heights[0], result.heights[i])
    assert alone.status[0] == result.status[i] and alone.branch[0] == result.branch[i]


# -- options -----------------------------------------------------------------------------------

odd_ints = st.one_of(
    st.integers(-3, 70),
    st.sampled_from([2**31, 2**31 - 1, 2**32 + 4, 2**63, -(2**31), 4096, 4097]),
    st.sampled_from([1.0, 2.5, True, False, "8", None, np.int64(4), np.int32(2**31 - 1)]),
)


@st.composite
def one_odd(draw, good: dict, odd: dict):
    """The options of ``good`` (strategies), at most one of them drawn from ``odd`` instead."""
    pick = draw(st.sampled_from([None, *sorted(odd)]))
    return {k: draw(odd[k] if k == pick else v) for k, v in good.items()}


table_options = one_odd(
    dict(
        samples=st.integers(1, 24),
        hull_grid=st.integers(1, 6),
        hull_check=st.booleans(),
        tol=st.floats(0, 0.01),
        chunk_size=st.one_of(st.none(), st.integers(1, 4)),
    ),
    dict(
        samples=odd_ints,
        hull_grid=odd_ints,
        hull_check=st.sampled_from([np.bool_(True), 1, "yes", None]),
        tol=st.sampled_from(
            [np.float32(1e-3), np.int64(0), -1e-4, math.nan, math.inf, True, "0.1", None, 2**40]
        ),  # fmt: skip
        chunk_size=odd_ints,
    ),
)


@FAST
@given(kw=table_options)
def test_fuzz_evaluate_options(scene, kw):
    samples, hull_grid, hull_check = kw["samples"], kw["hull_grid"], kw["hull_check"]
    tol, chunk_size = kw["tol"], kw.pop("chunk_size")
    fleet = dict(cx=[0.0, -12.0, 15.0], cz=[0.0, 0.0, -22.0], heading_deg=90.0, length=6.5,
                 width=3.3, clearance=0.45)  # fmt: skip

    def is_int(v, lo, hi):
        return isinstance(v, (int, np.integer)) and not isinstance(v, bool) and lo <= v <= hi

    valid = (
        is_int(samples, 1, MAX_SAMPLES)
        and is_int(hull_grid, 1, MAX_HULL_GRID)
        and isinstance(hull_check, (bool, np.bool_))
        and isinstance(tol, (int, float, np.integer, np.floating))  # NumPy scalars are numbers
        and not isinstance(tol, bool)
        and math.isfinite(tol)
        and tol >= 0
        and (chunk_size is None or is_int(chunk_size, 1, MAX_CHUNK_VEHICLES))
    )
    try:
        result = wt.evaluate(scene, fleet, device="cpu", chunk_size=chunk_size, **kw)
    except EXPECTED as e:
        assert not valid, kw
        assert "np." not in str(e), e  # plain numbers (not np.float32(nan); issue #23)
        event("refused")
        return
    event("evaluated")
    assert valid, kw  # nothing out of bounds slips through (int32 wrap)
    assert (result.rays >= 4).all()
    strike = wt.evaluate(scene, fleet, device="cpu", samples=samples, hull_check=False)
    np.testing.assert_array_equal(result.y if not hull_check else strike.y, strike.y)


sweep_kw = one_odd(
    dict(
        steps=st.integers(0, 30),
        record_every=st.integers(0, 3),
        chunk_steps=st.integers(1, 40),
        chunk_routes=st.one_of(st.none(), st.integers(1, 3)),
        workers=st.one_of(st.none(), st.integers(1, 3)),
        dt=st.floats(0.01, 1.0),
    ),
    dict(
        steps=odd_ints,
        record_every=odd_ints,
        chunk_steps=odd_ints,
        chunk_routes=odd_ints,
        workers=odd_ints,
        dt=st.sampled_from([np.float32(0.5), 0.0, -1.0, math.nan, True, "0.2"]),
    ),
)


@FAST
@given(kw=sweep_kw)
def test_fuzz_sweep_options(scene, kw):
    workers = kw["workers"]
    try:
        opts = SweepOptions(**kw)
    except EXPECTED as e:
        assert "np." not in str(e), e
        event("refused")
        return
    assert 0 <= opts.steps <= 2**30 and 1 <= opts.chunk_steps <= 2**30
    assert 0 <= opts.record_every <= opts.steps
    if opts.steps <= 40 and (workers is None or workers <= 4):
        routes = wt.Routes(cx=[0.0, -12.0], cz=[0.0, 0.0], heading_deg=90.0)
        event("swept")
        res = wt.sweep(scene, routes, device="cpu", **kw)
        assert (res.steps_taken == opts.steps).all()  # no wrap: every step ran


# -- CSV fleet files ---------------------------------------------------------------------------


@FAST
@given(
    rows=st.lists(
        st.integers(0, 12).flatmap(
            lambda k: st.lists(
                st.floats(-50, 50, width=32).map(lambda v: f"{v:g}"),
                min_size=6 if k > 1 else 5 + 2 * k,  # a few rows one field short or long
                max_size=6 if k > 1 else 5 + 2 * k,
            )
        ),
        min_size=1,
        max_size=6,
    )
)
def test_fuzz_csv_fleets(rows):
    header = list(FLEET_FIELDS)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fleet.csv"
        path.write_text(",".join(header) + "\n" + "".join(",".join(r) + "\n" for r in rows))
        ragged = [i for i, r in enumerate(rows) if len(r) != len(header)]
        try:
            table = read_fleet_table(path)
        except ValueError as e:
            assert ragged, e
            event("ragged")
            assert f"line {ragged[0] + 2} has {len(rows[ragged[0]])} fields" in str(e)
            return
        assert not ragged
        assert list(table.columns) == header and len(table) == len(rows)
        expected = np.array([[float(v) for v in r] for r in rows])
        np.testing.assert_array_equal(table.to_numpy(np.float64), expected)


# -- small scene files -------------------------------------------------------------------------

feature_values = st.one_of(
    st.floats(-5, 12), st.sampled_from([0.0, -1.0, math.inf, "x", True, [1.0]])
)


@st.composite
def scene_files(draw):
    """A flat 30 x 30 m terrain with one ridge or crater, some keys odd or missing."""
    kind = draw(st.sampled_from(["ridge", "crater"]))
    keys = (
        ["cx", "cz", "yaw_deg", "top_length", "top_width", "height", "side_run", "end_run"]
        if kind == "ridge"
        else ["cx", "cz", "radius", "depth"]
    )
    good = dict(cx=0.0, cz=0.0, yaw_deg=20.0, top_length=8.0, top_width=2.0, height=1.0,
                side_run=2.0, end_run=2.0, radius=4.0, depth=1.0)  # fmt: skip
    lines = ['[terrain]\nkind = "flat"\nsize = [30.0, 30.0]\ncell = 1.0\n'
             'origin = [-15.0, -15.0]\n', f'[[feature]]\nkind = "{kind}"']  # fmt: skip
    odd = draw(st.sampled_from([None, None, *keys]))  # at most one key odd or missing
    for key in keys:
        value = good[key]
        if key == odd:
            if draw(st.booleans()):
                continue  # a missing key
            value = draw(feature_values)
        text = f'"{value}"' if isinstance(value, str) else str(value).lower()
        if isinstance(value, list):
            text = "[1.0]"
        elif isinstance(value, float) and math.isinf(value):
            text = "inf"
        lines.append(f"{key} = {text}")
    return "\n".join(lines) + "\n"


@settings(max_examples=12, deadline=None)
@given(text=scene_files())
def test_fuzz_scene_files(text):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "s.toml"
        path.write_text(text)
        try:
            sc = wt.Scene.load(path)
        except EXPECTED as e:
            assert str(e)
            event("refused")
            return
        event("built")
        assert np.isfinite(sc.vertices).all() and len(sc.features) == 1
        h = wt.ray_heights(sc, np.array([[0.0, 0.0], [14.0, 14.0]]), device="cpu")
        assert np.isfinite(h).all()  # the scene is hit everywhere inside it
