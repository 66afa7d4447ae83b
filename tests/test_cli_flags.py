"""The generated flags of ``warp-terrain map`` and ``sweep``: the vehicle fields'
(``cli.common.vehicle_flags``, from the vehicle table) and the options' (``option_flags``)."""

from __future__ import annotations

from typing import Annotated

import pytest
import typer
from typer.testing import CliRunner

from warp_terrain.cli import app
from warp_terrain.cli.common import option_flags, per_vehicle_fields, vehicle_flag, vehicle_flags
from warp_terrain.cli.map import MAP_VEHICLE_FIELDS
from warp_terrain.cli.sweep import SWEEP_VEHICLE_FIELDS
from warp_terrain.options import TableOptions
from warp_terrain.vehicle import DEFAULT_TANK, FIELDS

#: The vehicle fields a command has no flag of, and why; every other field of the table must
#: be one of its generated flags (a field added to the table fails here until it is decided).
NOT_FLAGS = {
    "map": {"y_ref": "--y-ref is the map's own level, for every vehicle", "reach": "no flag"},
    "sweep": {
        "length": "the default tank's",
        "width": "the default tank's",
        "y_ref": "no flag",
        "reach": "no flag",
    },
}
#: The flags as they were declared by hand (their names must not change).
FLAGS = {
    "map": [
        "--length",
        "--width",
        "--clearance",
        "--max-pitch",
        "--max-roll",
        "--override-diameter",
        "--hull-height",
    ],  # fmt: skip
    "sweep": ["--clearance", "--max-pitch", "--max-roll", "--override-diameter", "--hull-height"],
}


def _options(command: str) -> dict[str, typer.core.click.Option]:
    click_command = typer.main.get_command(app).commands[command]
    return {p.opts[0]: p for p in click_command.params if p.opts[0].startswith("--")}


@pytest.mark.parametrize(
    "command, fields", [("map", MAP_VEHICLE_FIELDS), ("sweep", SWEEP_VEHICLE_FIELDS)]
)
def test_the_vehicle_flags_cover_exactly_the_intended_fields(command, fields):
    assert set(fields) == set(FIELDS) - set(NOT_FLAGS[command])
    assert [vehicle_flag(name) for name in fields] == FLAGS[command]
    options = _options(command)
    for name in fields:
        option = options[vehicle_flag(name)]  # KeyError: the field's flag went missing
        f = FIELDS[name]
        assert option.help.startswith(f"{f.doc} [{f.unit}]; a number "), option.help
        assert option.multiple == (command == "map")
    for name in NOT_FLAGS[command]:
        if name != "y_ref":  # map's own --y-ref
            assert vehicle_flag(name) not in options


def test_the_vehicle_flags_keep_their_defaults():
    m, s = _options("map"), _options("sweep")
    for name in ("length", "width", "clearance"):
        assert m[vehicle_flag(name)].default == [DEFAULT_TANK[name]]
    for name in ("max_pitch_deg", "max_roll_deg", "override_diameter", "hull_height"):
        assert m[vehicle_flag(name)].default is None
    assert s["--clearance"].default == DEFAULT_TANK["clearance"]
    assert s["--override-diameter"].default == 0.0
    for name in ("max_pitch_deg", "max_roll_deg", "hull_height"):
        assert s[vehicle_flag(name)].default is None
        assert "default off" in s[vehicle_flag(name)].help
    assert "one per --length" in m["--width"].help
    assert "one, or one per vehicle" in m["--max-pitch"].help


def test_vehicle_flags_and_option_flags_stack():
    """Both decorators on one command: each dict arrives, the own parameters stay in place."""
    got = {}

    @option_flags(TableOptions, defaults={"samples": 8})
    @vehicle_flags(["length", "width", "max_pitch_deg"], per_vehicle=True)
    def command(
        first: Annotated[str, typer.Argument()],
        vehicle: dict | None = None,
        last: Annotated[int, typer.Option()] = 3,
        options: dict | None = None,
    ) -> None:
        got.update(first=first, vehicle=vehicle, last=last, options=options)

    names = list(command.__signature__.parameters)
    assert names[:5] == ["first", "length", "width", "max_pitch", "last"]
    assert names[5:] == [f for f in TableOptions.__dataclass_fields__]
    cli = typer.Typer()
    cli.command()(command)
    res = CliRunner().invoke(cli, ["x", "--length", "5", "--length", "6", "--width", "2",
                                   "--width", "3", "--max-pitch", "30", "--tol", "0.01"])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert got["vehicle"] == {"length": [5.0, 6.0], "width": [2.0, 3.0], "max_pitch_deg": [30.0]}
    assert got["options"]["samples"] == 8 and got["options"]["tol"] == 0.01
    assert got["first"] == "x" and got["last"] == 3
    assert per_vehicle_fields(got["vehicle"]) == [
        {"length": 5.0, "width": 2.0, "max_pitch_deg": 30.0},
        {"length": 6.0, "width": 3.0, "max_pitch_deg": 30.0},
    ]


def test_vehicle_flags_refuse_what_is_not_a_vehicle_field():
    with pytest.raises(ValueError, match="not vehicle fields"):
        vehicle_flags(["length", "max_pitch"])  # the flag's name, not the field's
    with pytest.raises(ValueError, match=r"\['width'\] are not in"):
        vehicle_flags(["length"], defaults={"width": 3.0})
    with pytest.raises(ValueError, match="needs a size"):
        vehicle_flags(["max_pitch_deg"], per_vehicle=True)

    def clashing(clearance: float = 0.0, vehicle: dict | None = None) -> None: ...

    with pytest.raises(ValueError, match="are its own parameters"):
        vehicle_flags(["clearance"])(clashing)
    with pytest.raises(TypeError, match="no parameter 'vehicle'"):
        vehicle_flags(["clearance"])(lambda options=None: None)


def test_per_vehicle_messages(capsys):
    for values, message in (
        (
            {"length": [5.0], "width": [2.0, 3.0], "clearance": [0.4]},
            "give one --width and one --clearance per --length: got 1 --length, 2 --width, "
            "1 --clearance",
        ),
        (
            {"length": [5.0, 6.0], "hull_height": [1.0, 2.0, 3.0]},
            "give one --hull-height, or one per vehicle (2), got 3",
        ),
    ):
        with pytest.raises(typer.Exit):
            per_vehicle_fields(values)
        assert message in " ".join(capsys.readouterr().out.split())
    assert per_vehicle_fields({"length": [5.0], "hull_height": None}) == [
        {"length": 5.0, "hull_height": None}
    ]
