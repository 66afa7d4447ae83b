"""``warp-terrain evaluate`` and ``warp-terrain bench`` (registered on the app in __init__.py)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from ..checks import shown
from ..options import EvaluateOptions, TableOptions
from .common import (
    EXIT_FAILURE,
    LoadCell,
    console,
    load_or_exit,
    option_flags,
    out_of_memory_fails,
)
from .common import fail as _fail


@option_flags(EvaluateOptions)
def evaluate_command(
    scene: Annotated[str, typer.Argument(help="Bundled scene name or scene TOML path.")],
    fleet: Annotated[
        Path | None,
        typer.Argument(
            help="Fleet table (.csv or .parquet) with cx, cz, heading_deg (or azimuth_deg, "
            "clockwise from north), length, width, clearance [, max_pitch_deg, max_roll_deg; "
            "empty = off]; other columns (ids, labels) are copied to the output."
        ),
    ] = None,
    random: Annotated[int | None, typer.Option(help="Evaluate N random vehicles instead.")] = None,
    seed: Annotated[int, typer.Option(help="Seed of the random fleet.")] = 0,
    device: Annotated[str | None, typer.Option(help="cpu, cuda or cuda:N (default: best).")] = None,
    workers: Annotated[int | None, typer.Option(help="CPU threads (default: all cores).")] = None,
    output: Annotated[
        Path, typer.Option("--output", "-o", help="Result table (.parquet or .csv).")
    ] = Path("results/evaluate.parquet"),
    cell: LoadCell = None,
    options: dict | None = None,  # the EvaluateOptions flags, by field (option_flags)
) -> None:
    """Fit every vehicle of a fleet to a scene; write one row per vehicle."""

    from ..bench import random_fleet
    from ..checks import BYTES_PER_VEHICLE, atomic_path, check_memory, check_output_file
    from ..evaluate import evaluate
    from ..fleet import Fleet, read_fleet_table
    from ..options import MAX_VEHICLES, check_workers, int_option

    # every option checked before the scene is built or anything runs
    if (fleet is None) == (random is None):
        _fail("give either a FLEET file or --random N (not both)")
    if output.suffix.lower() not in (".parquet", ".csv"):
        _fail(f"--output must end in .parquet or .csv, got {shown(output.name)}")
    try:
        if random is not None:
            int_option("--random", random, 1, MAX_VEHICLES)
            check_memory(
                f"--random {random:,} vehicles", random * BYTES_PER_VEHICLE, "evaluate fewer"
            )
        options = EvaluateOptions(**options)
        check_workers(workers)
        check_output_file(output, "--output")
    except (ValueError, TypeError, OSError) as e:
        _fail(str(e))
    sc = load_or_exit(scene, cell)
    try:
        table = random_fleet(sc, random, seed) if random is not None else read_fleet_table(fleet)
        fl = Fleet.from_any(table)
        start = time.perf_counter()
        with out_of_memory_fails("evaluate fewer vehicles at a time"):
            result = evaluate(
                sc,
                fl,
                device=device,
                options=options,
                workers=workers,
                progress=len(fl) >= 4_000_000,  # a bar for batches that take seconds
            )
        seconds = time.perf_counter() - start
    except (ValueError, TypeError, OSError) as e:
        _fail(str(e))
    try:
        with atomic_path(output) as tmp:
            if output.suffix.lower() == ".csv":
                result.to_csv(tmp, fl)
            else:
                result.to_parquet(tmp, fl, seed=seed if random is not None else None)
    except OSError as e:
        _fail(f"cannot write --output {output}: {e}", code=EXIT_FAILURE)
    counts = result.counts()
    t = Table(
        title=f"{len(result):,} vehicles on {sc.name} in {seconds:.2f} s (first call "
        "includes kernel load and BVH build)"
    )
    t.add_column("status")
    t.add_column("vehicles", justify="right")
    for name, n in counts["status"].items():
        t.add_row(name, f"{n:,}")
    b = Table(title="branches")
    b.add_column("branch")
    b.add_column("vehicles", justify="right")
    for name, n in counts["branch"].items():
        if n:
            b.add_row(name, f"{n:,}")
    console.print(t, b)
    console.print(f"wrote {output}")


@option_flags(TableOptions)
def bench_command(
    device: Annotated[str | None, typer.Option(help="cpu, cuda or cuda:N (default: best).")] = None,
    scene: Annotated[str, typer.Option(help="Scene to cast against.")] = "proving_ground",
    rays: Annotated[int, typer.Option(help="Random vertical rays per run.")] = 2_000_000,
    vehicles: Annotated[int, typer.Option(help="Random vehicles per run.")] = 500_000,
    repeats: Annotated[int, typer.Option(help="Timed repeats (median reported).")] = 5,
    workers: Annotated[int | None, typer.Option(help="CPU threads for evaluate().")] = None,
    cell: LoadCell = None,
    options: dict | None = None,  # the TableOptions flags, by field (option_flags)
) -> None:
    """Measure rays/s and vehicles/s on this machine (median of repeats, after warm-up)."""

    from .. import bench
    from ..checks import BYTES_PER_VEHICLE, check_memory
    from ..device_scene import resolve_device
    from ..options import MAX_VEHICLES, check_workers, int_option
    from ..scene.model import uses_heightfield

    try:
        for name, v in (("rays", rays), ("vehicles", vehicles), ("repeats", repeats)):
            int_option(f"--{name}", v, 1, MAX_VEHICLES)
        check_memory(f"--rays {rays:,}", rays * 32, "cast fewer")
        check_memory(f"--vehicles {vehicles:,}", vehicles * BYTES_PER_VEHICLE, "use fewer")
        check_workers(workers)
        table = TableOptions(**options)
        dev = resolve_device(device)
    except (ValueError, TypeError) as e:
        _fail(str(e))
    sc = load_or_exit(scene, cell)
    setup = bench.setup_times(sc, dev)
    rows = bench.bench_rays(sc, rays, dev, repeats)
    eval_rows, per_vehicle = bench.bench_evaluate(
        sc, vehicles, dev, repeats, options=table, workers=workers
    )
    t = Table(title=f"warp_terrain bench on {dev.alias} ({dev.name}), {sc.name}: {sc.size_text}")
    for col in ("what", "count", "median [ms]", "rate"):
        t.add_column(col, justify="left" if col == "what" else "right")
    for r in rows + eval_rows:
        t.add_row(
            f"{r.name} {r.note}",
            f"{r.count:,}",
            f"{1e3 * r.median_s:.1f}",
            f"{r.rate / 1e6:,.2f} M {r.unit}/s",
        )
    console.print(t)
    console.print(
        f"{per_vehicle:.2f} rays per vehicle; {'heightfield' if uses_heightfield(sc) else 'BVH'} "
        f"build {setup['bvh_build_s']:.2f} s; kernel "
        f"load {sum(v for k, v in setup.items() if k.startswith('load_')):.2f} s (compile when "
        "not cached)"
    )
