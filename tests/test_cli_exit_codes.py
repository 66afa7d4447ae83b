"""README's one table of command-line exit codes is the code's (``cli.common.EXIT_CODES``), and
each kind of failure it names exits with its code (issue #23: README said an unwritable
``--out`` exits 1, the code and tests 2)."""

from __future__ import annotations

import errno
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

from warp_terrain.cli import app
from warp_terrain.cli.common import EXIT_BAD_INPUT, EXIT_CODES, EXIT_FAILURE, EXIT_OK

README = Path(__file__).resolve().parents[1] / "README.md"
runner = CliRunner()


def readme_table() -> dict[int, str]:
    """The rows of README's exit code table (the one table with a ``| code | meaning |``
    header)."""
    text = README.read_text()
    assert text.count("| code | meaning |") == 1, "README must have one exit code table"
    block = text.split("| code | meaning |\n|---|---|\n", 1)[1].split("\n\n", 1)[0]
    rows = [re.fullmatch(r"\| (\d+) \| (.+) \|", line) for line in block.splitlines()]
    assert all(rows), block
    return {int(m.group(1)): m.group(2) for m in rows}


def test_readme_table_is_the_code():
    assert readme_table() == EXIT_CODES
    assert (EXIT_OK, EXIT_FAILURE, EXIT_BAD_INPUT) == (0, 1, 2)


SWEEP = ["sweep", "--scene", "flat_crater", "--routes", "3", "--steps", "2", "--no-png",
         "--no-progress", "--device", "cpu"]  # fmt: skip


def _full_disk(monkeypatch) -> None:
    import pyarrow.parquet as pq

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(pq, "write_table", full)


def _no_device_memory(monkeypatch) -> None:
    import importlib

    def full(*args, **kwargs):
        raise RuntimeError("Failed to allocate 4096 bytes on device 'cuda:0'")

    monkeypatch.setattr(importlib.import_module("warp_terrain.sweep"), "sweep", full)


@pytest.mark.parametrize(
    "args, setup, code",
    [
        (SWEEP, None, EXIT_OK),
        (SWEEP, _full_disk, EXIT_FAILURE),  # an I/O error writing results
        (SWEEP, _no_device_memory, EXIT_FAILURE),  # out of memory
        (["sweep", "--routes", "0"], None, EXIT_BAD_INPUT),  # an option
        (["sweep", "--no-such-option"], None, EXIT_BAD_INPUT),  # typer's usage error
        (["scene", "show", "none.toml"], None, EXIT_BAD_INPUT),  # a missing scene file
        (["evaluate", "flat_crater", "none.csv"], None, EXIT_BAD_INPUT),  # a fleet file
        (["sweep", "--out", "/proc/x/out"], None, EXIT_BAD_INPUT),  # an unwritable --out
    ],
)
def test_each_kind_of_failure_exits_with_its_code(args, setup, code, monkeypatch, tmp_path):
    if setup is not None:
        setup(monkeypatch)
    if args is SWEEP:
        args = [*args, "--out", str(tmp_path / "s")]
    res = runner.invoke(app, args)
    assert res.exit_code == code, res.output
    if code != EXIT_OK and "--no-such-option" not in args:
        assert res.output.startswith("error: ") and res.output.count("\n") == 1, res.output
