"""The one vehicle record (#22 item 3): ``vehicle.VEHICLE_FIELDS`` drives Fleet, Routes, the
map's Vehicle and the kernels' structs; a limit that is off is spelled ``inf``."""

from __future__ import annotations

import inspect
import math
import re

import numpy as np
import pytest
import warp as wp
from warp_terrain.kernels.evaluate import FleetArrays, vehicle_at
from warp_terrain.kernels.evaluate import Vehicle as KernelVehicle
from warp_terrain.kernels.sweep import RouteParams, route_vehicle

import warp_terrain as wt
from warp_terrain import mobility
from warp_terrain.device_arrays import device_fleet
from warp_terrain.schedules import fleet_arrays
from warp_terrain.sweep.local import _HostRoutes
from warp_terrain.vehicle import (
    DEFAULT_TANK,
    FIELDS,
    KERNEL_FLEET_FIELDS,
    LIMIT_FIELDS,
    OFF,
    OFF_FIELDS,
    POSE_FIELDS,
    VEHICLE_FIELDS,
)

KERNEL_NAMES = [f.kernel for f in VEHICLE_FIELDS]


def distinct_values() -> dict[str, float]:
    """A valid value of every vehicle field, each different (so a field copied into another's
    slot, or not at all, shows)."""
    return {f.name: max(f.low, 0.0) + 1.25 + 0.5 * i for i, f in enumerate(VEHICLE_FIELDS)}


def expected_kernel_values(values: dict[str, float]) -> dict[str, np.float32]:
    """What the kernels should read for ``values``: float32, then the row's scale."""
    return {f.kernel: f.to_kernel(np.float32(values[f.name])) for f in VEHICLE_FIELDS}


def test_kernel_structs_hold_the_table_in_order():
    """The hand-written Warp structs have one field per table row, named and ordered as the
    table says: a new row fails here until it is in FleetArrays, Vehicle and RouteParams."""
    assert list(FleetArrays.vars) == list(KERNEL_FLEET_FIELDS)
    assert list(KERNEL_FLEET_FIELDS) == [*POSE_FIELDS, *KERNEL_NAMES]
    assert list(KernelVehicle.vars) == ["c", "heading", *KERNEL_NAMES]
    assert RouteParams.vars["vehicle"].type is KernelVehicle  # a route holds the record


@wp.kernel
def _vehicle_at_kernel(fleet: FleetArrays, out: wp.array(dtype=KernelVehicle)):
    i = wp.tid()
    out[i] = vehicle_at(fleet, i)


@wp.kernel
def _route_vehicle_kernel(params: wp.array(dtype=RouteParams), out: wp.array(dtype=KernelVehicle)):
    i = wp.tid()
    out[i] = route_vehicle(params[i], wp.vec2(1.5, -2.5), 33.0, wp.nan)


def test_every_field_reaches_the_kernels_vehicle_through_a_fleet():
    """device_fleet -> fleet_arrays -> vehicle_at carries every row, converted by its scale
    (a row missing from the conversion or the copy reads 0 or another field's value)."""
    values = distinct_values()
    arrays = device_fleet({"cx": np.float32([4.0]), "cz": 5.0, "heading_deg": 6.0, **values})
    out = wp.empty(1, dtype=KernelVehicle, device="cpu")
    wp.launch(_vehicle_at_kernel, dim=1, inputs=[fleet_arrays(arrays)], outputs=[out],
              device="cpu")  # fmt: skip
    got = out.numpy()[0]
    for k, want in expected_kernel_values(values).items():
        assert got[k] == want, k
    assert got["heading"] == 6.0 and tuple(got["c"]) == (4.0, 5.0)


def test_every_field_reaches_the_kernels_vehicle_through_routes():
    """Routes -> the local engine's RouteParams -> route_vehicle carries every row alike."""
    values = distinct_values()
    routes = wt.Routes(cx=[0.0, 1.0], cz=0.0, **values)
    host = _HostRoutes(routes, 0, wt.Scene.load("flat_ridge"))
    params = wp.array(host.params, dtype=RouteParams, device="cpu")
    out = wp.empty(2, dtype=KernelVehicle, device="cpu")
    wp.launch(_route_vehicle_kernel, dim=2, inputs=[params], outputs=[out], device="cpu")
    got = out.numpy()
    for k, want in expected_kernel_values(values).items():
        assert (got[k] == want).all(), k
    assert (got["heading"] == 33.0).all() and (got["c"] == [1.5, -2.5]).all()


def test_the_map_passes_every_field_of_its_vehicle(monkeypatch):
    """mobility_map hands each field of the Vehicle record to the evaluator."""
    seen = {}
    real = mobility.evaluate_device

    def spy(scene, fleet, **kw):
        seen.update(fleet)
        return real(scene, fleet, **kw)

    monkeypatch.setattr(mobility, "evaluate_device", spy)
    values = distinct_values()
    wt.mobility_map(wt.Scene.load("flat_crater"), wt.Vehicle(**values), cell=10.0, headings=2,
                    device="cpu")  # fmt: skip
    assert {k: seen[k] for k in FIELDS} == values


def _bad_value(f) -> float:
    return f.low - 1.0 if f.strict else f.low - 0.5


@pytest.mark.parametrize("f", VEHICLE_FIELDS, ids=lambda f: f.name)
def test_every_field_is_checked_by_its_rule_everywhere(f):
    """The table's rule, in its words, in a Fleet, Routes, evaluate_device and a Vehicle."""
    if f.low == -math.inf:  # y_ref: every finite height keeps the rule
        with pytest.raises(ValueError, match=f"'{f.name}' must be finite"):
            wt.Fleet(cx=0.0, cz=0.0, heading_deg=0.0, **DEFAULT_TANK, **{f.name: math.inf})
        return
    good = {k: v for k, v in DEFAULT_TANK.items()}
    bad = {**good, f.name: _bad_value(f)}
    match = re.escape(f"'{f.name}' {f.rule}")
    with pytest.raises(ValueError, match=match):
        wt.Fleet(cx=0.0, cz=0.0, heading_deg=0.0, **bad)
    with pytest.raises(ValueError, match=match):
        wt.Routes(cx=0.0, cz=0.0, **bad)
    with pytest.raises(ValueError, match=match):
        device_fleet({"cx": np.zeros(2, np.float32), "cz": 0.0, "heading_deg": 0.0, **bad})
    with pytest.raises(ValueError, match=match):
        wt.Vehicle(**bad)
    with pytest.raises(ValueError, match=f"'{f.name}' must be finite"):
        wt.Vehicle(**{**good, f.name: math.nan if f.off is None or not math.isnan(f.off)
                      else math.inf})  # fmt: skip


def test_constructors_take_every_field_with_the_tables_default():
    """Fleet, Routes and Routes.random spell their keywords out (docs, IDE help): each has
    every row, with the table's default (a fleet's required sizes none), documented."""
    for fn, doc, required_default in (
        (wt.Fleet, wt.Fleet.__doc__, inspect.Parameter.empty),
        (wt.Routes, wt.Routes.__doc__, None),
        (wt.Routes.random, wt.Routes.random.__doc__ + wt.Routes.__doc__, None),
    ):
        params = inspect.signature(fn).parameters
        for f in VEHICLE_FIELDS:
            want = f.default if required_default is None or not f.required else required_default
            got = params[f.name].default
            same = got == want or (isinstance(got, float) and math.isnan(got) and math.isnan(want))
            assert same, (fn.__qualname__, f.name)
            assert f.name in doc, (fn.__qualname__, f.name, "not documented")
    assert DEFAULT_TANK == {"length": 7.0, "width": 3.5, "clearance": 0.45}
    for cls in (wt.Fleet, wt.Routes):  # and each is an attribute (a column)
        assert set(FIELDS) <= set(cls.__dataclass_fields__), cls


def test_off_is_inf_and_none_is_read_as_off(tmp_path):
    """One spelling: a limit that is off is inf in a Vehicle, a Fleet, Routes and the kernels;
    None (and an omitted limit) reads as inf; files write null, and null reads back as inf."""
    assert OFF == math.inf and set(LIMIT_FIELDS) == {"max_pitch_deg", "max_roll_deg"}
    # the SPEC §13 level fields are off as NaN (every kernel comparison false)
    assert set(OFF_FIELDS) - set(LIMIT_FIELDS) == {"y_ref", "reach", "hull_height"}
    assert all(math.isnan(FIELDS[k].off) for k in set(OFF_FIELDS) - set(LIMIT_FIELDS))
    tank = dict(length=6.9, width=3.4, clearance=0.45)
    for v in (wt.Vehicle(**tank), wt.Vehicle(**tank, max_pitch_deg=None, max_roll_deg=None),
              wt.Vehicle(**tank, max_pitch_deg=math.inf, max_roll_deg=np.inf)):  # fmt: skip
        assert v.max_pitch_deg == math.inf and v.max_roll_deg == math.inf
        assert v.as_dict()["max_pitch_deg"] is None  # files: null
    assert wt.Vehicle.from_any({**tank, "max_roll_deg": None}).max_roll_deg == math.inf
    pose = dict(cx=[0.0, 1.0], cz=0.0, heading_deg=0.0)
    for limits in ({}, {"max_pitch_deg": None}, {"max_pitch_deg": math.inf}):
        fleet = wt.Fleet(**pose, **tank, **limits)
        assert fleet.max_pitch_deg[0] == np.float32(np.inf), limits
        routes = wt.Routes(cx=0.0, cz=0.0, **limits)
        assert routes.max_pitch_deg[0] == np.float32(np.inf), limits
    arrays = device_fleet({"cx": np.zeros(2, np.float32), "cz": 0.0, "heading_deg": 0.0, **tank})
    assert arrays["max_pitch"].numpy()[0] == np.inf and arrays["max_roll"].numpy()[0] == np.inf
    # a Parquet round trip: off written as null, read back as off
    scene = wt.Scene.load("flat_ridge")
    fleet = wt.Fleet(**pose, **tank, max_roll_deg=[math.inf, 9.0])
    result = wt.evaluate(scene, fleet, device="cpu")
    path = tmp_path / "r.parquet"
    result.to_parquet(path, fleet)
    import pandas as pd

    table = pd.read_parquet(path)
    assert table["max_roll_deg"].isna().tolist() == [True, False]
    back = wt.Fleet.from_any(table[[*POSE_FIELDS, *FIELDS]])
    np.testing.assert_array_equal(back.max_roll_deg, [np.inf, 9.0])
    np.testing.assert_array_equal(back.max_pitch_deg, [np.inf, np.inf])


def test_a_map_title_names_only_the_limits_that_are_on():
    """The picture's title reads the record's off spelling (inf, not None)."""
    from warp_terrain.mobility_plot import limits_label

    tank = dict(length=6.9, width=3.4, clearance=0.45)
    assert limits_label(wt.Vehicle(**tank)) == ""
    assert limits_label(wt.Vehicle(**tank, max_roll_deg=None)) == ""
    assert limits_label(wt.Vehicle(**tank, max_pitch_deg=8.0)) == "pitch <= 8 deg"
    both = wt.Vehicle(**tank, max_pitch_deg=8, max_roll_deg=12.5)
    assert limits_label(both) == "pitch <= 8 deg, roll <= 12.5 deg"


def test_off_spellings_give_the_same_map():
    """A map with its limits None, inf or omitted is one map (bit for bit)."""
    scene = wt.Scene.load("flat_ridge")
    tank = dict(length=6.9, width=3.4, clearance=0.45, max_pitch_deg=8.0)
    common = dict(cell=4.0, headings=4, region=(-20, -12, 20, 12), device="cpu")
    maps = [wt.mobility_map(scene, wt.Vehicle(**tank, **lim), **common)
            for lim in ({}, {"max_roll_deg": None}, {"max_roll_deg": math.inf})]  # fmt: skip
    for m in maps[1:]:
        for name, layer in m.layers().items():
            np.testing.assert_array_equal(layer, maps[0].layers()[name], err_msg=name)
