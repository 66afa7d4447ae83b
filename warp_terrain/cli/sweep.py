"""``warp-terrain sweep``: a Monte-Carlo route sweep (SPEC §10) with a table, Parquet and PNG.

Registered on the main app in ``warp_terrain/cli/__init__.py``. Example::

    warp-terrain sweep                                  # 10,000 routes x 500 steps, proving_ground
    warp-terrain sweep --scene flat_crater --routes 500 --steps 200 --out /tmp/sweep
    warp-terrain sweep --engine ray --address auto --out /tmp/sweep   # on a Ray cluster
    warp-terrain sweep --engine ray --address auto --out /tmp/sweep --resume
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Optional

import typer
from rich.table import Table

from ..checks import shown
from ..options import SweepOptions
from .common import (
    EXIT_FAILURE,
    LoadCell,
    console,
    fail,
    load_or_exit,
    option_flags,
    out_of_memory_fails,
    vehicle_flags,
    warn,
)

#: Blocked steps by cause: table label -> ``SweepResult.summary()`` key.
CAUSE_LABELS = {
    "belly strike": "blocked_belly_strike_pct",
    "too steep": "blocked_too_steep_pct",
    "no ground (off the map)": "blocked_no_ground_pct",
    "collision (objects, routes)": "blocked_collision_pct",
    "headroom (a roof)": "blocked_headroom_pct",
}

#: The vehicle fields ``sweep`` takes as flags, one value for every route (its size: the
#: default tank's ``length`` and ``width``).
SWEEP_VEHICLE_FIELDS = ("clearance", "max_pitch_deg", "max_roll_deg", "override_diameter",
                        "hull_height")  # fmt: skip


@option_flags(
    SweepOptions,
    defaults={"steps": 500, "dt": 0.2, "record_every": 10},
    extra_help={
        "steps": "at least 1 here",
        "seed": "also of the random starts and headings",
        "record_every": "capped at --steps here",
        "workers": "with --engine ray: CPU cores per Ray task (default 1)",
        "chunk_routes": "with --engine ray: routes per Ray task",
    },
)
@vehicle_flags(SWEEP_VEHICLE_FIELDS)
def sweep_command(
    routes: Annotated[
        int,
        typer.Option(
            help="number of routes (random starts and headings; with --interact on distinct "
            "cells a footprint diagonal wide)"
        ),
    ] = 10_000,
    scene: Annotated[
        str, typer.Option(help="bundled scene name or TOML scene file")
    ] = "proving_ground",
    cell: LoadCell = None,
    device: Annotated[
        Optional[str],  # noqa: UP045 (typer needs Optional on 3.10)
        typer.Option(help="Warp device: cpu, cuda:0, ... (default: CUDA if present, else cpu)"),
    ] = None,
    speed: Annotated[float, typer.Option(help="vehicle speed [m/s]")] = 5.0,
    heading_noise: Annotated[float, typer.Option(help="heading noise std per step [deg]")] = 2.0,
    block_turn: Annotated[
        float, typer.Option(help="after a blocked step turn by up to +-this [deg]")
    ] = 45.0,
    vehicle: dict | None = None,  # the vehicle-field flags, by field (vehicle_flags)
    engine: Annotated[
        str,
        typer.Option(help="local (this process) or ray (chunks as Ray tasks on a cluster)"),
    ] = "local",
    address: Annotated[
        Optional[str],  # noqa: UP045
        typer.Option(
            help="Ray cluster address (auto, HOST:6379, ray://HOST:10001; default: RAY_ADDRESS, "
            "a cluster started here with `ray start`, else a local one); --engine ray only"
        ),
    ] = None,
    resume: Annotated[
        bool,
        typer.Option(
            help="load the chunks an interrupted --engine ray sweep saved in OUT/chunks and run "
            "only the missing ones"
        ),
    ] = False,
    out: Annotated[Path, typer.Option(help="output folder")] = Path("results"),
    png: Annotated[bool, typer.Option(help="draw sweep.png")] = True,
    progress: Annotated[bool, typer.Option(help="show a progress bar")] = True,
    options: dict | None = None,  # the SweepOptions flags, by field (option_flags)
) -> None:
    """Sweep random routes across a scene; write OUT/sweep.parquet and OUT/sweep.png."""
    import warnings

    from ..checks import BYTES_PER_ROUTE, atomic_path, check_memory, check_output_dir
    from ..distributed import CheckpointWarning
    from ..options import MAX_ROUTES, int_option
    from ..sweep import Routes, sweep

    def show_warning(message, category, *args, **kwargs) -> None:
        warn(message)

    # every option checked (the same checks as the API's) before the scene is built
    if engine not in ("local", "ray"):
        fail(f"--engine must be local or ray, got {shown(engine)}")
    if engine == "local" and (address is not None or resume):
        fail("--address and --resume need --engine ray")
    try:
        int_option("--routes", routes, 1, MAX_ROUTES)
        check_memory(f"--routes {routes:,}", routes * BYTES_PER_ROUTE, "sweep fewer routes")
        steps = int_option("--steps", options["steps"], 1)
        record_every = int_option("--record-every", options["record_every"], 0)
        options = SweepOptions(**{**options, "record_every": min(record_every, steps)})
        check_output_dir(out, "--out")
    except (ValueError, TypeError, OSError) as e:
        fail(str(e))
    t0 = time.perf_counter()
    sc = load_or_exit(scene, cell)
    load_s = time.perf_counter() - t0
    try:
        rt = Routes.random(
            sc,
            routes,
            seed=options.seed,
            speed=speed,
            heading_noise_deg=heading_noise,
            block_turn_deg=block_turn,
            **vehicle,  # None: the field's default (a limit: off)
            apart=options.interact,  # interacting routes must start apart
        )
        t1 = time.perf_counter()
        with (
            out_of_memory_fails("sweep fewer --routes (or --record-every 0)"),
            warnings.catch_warnings(),
        ):
            # damaged or foreign checkpoint chunks: one line each, every time
            warnings.simplefilter("always", CheckpointWarning)
            warnings.showwarning = show_warning
            result = sweep(
                sc,
                rt,
                device=device,
                progress=progress,
                options=options,
                **(
                    dict(engine="ray", address=address, checkpoint_dir=out, resume=resume)
                    if engine == "ray"
                    else {}
                ),
            )
        total_s = time.perf_counter() - t1
    except (ValueError, TypeError, ImportError, ConnectionError) as e:
        fail(str(e))
    except OSError as e:  # a full disk while checkpointing, ...
        fail(str(e), code=EXIT_FAILURE)
    parquet = out / "sweep.parquet"
    try:
        with atomic_path(parquet) as tmp:
            result.to_parquet(tmp)
        t2 = time.perf_counter()
        if png:
            from ..sweep_plot import sweep_png

            with atomic_path(out / "sweep.png") as tmp:
                sweep_png(sc, result, tmp)
        plot_s = time.perf_counter() - t2
    except OSError as e:
        fail(f"cannot write to --out {out}: {e}", code=EXIT_FAILURE)

    s = result.summary()
    t = Table(title=f"sweep on {sc.name} ({result.device})", show_header=False)
    t.add_column("", style="bold")
    t.add_column("", justify="right")
    t.add_row("routes", f"{s['routes']:,}")
    if result.extra.get("engine") == "ray":
        x = result.extra
        t.add_row(
            "ray chunks: run / loaded",
            f"{x['chunks_run']:,} / {x['chunks_loaded']:,} of {x['chunk_routes']:,} routes",
        )
    t.add_row("route-steps", f"{s['route_steps']:,}")
    t.add_row("stepping [s]", f"{result.seconds:.2f}")
    t.add_row("route-steps/s", f"{s['route_steps_per_s']:,.0f}")
    t.add_row("blocked steps", f"{s['blocked_pct']:.2f} %")
    for label, key in CAUSE_LABELS.items():
        t.add_row(f"  {label}", f"{s[key]:.3g} %")
    t.add_row("mean distance [m]", f"{s['mean_distance_m']:.1f}")
    for name in ("max_pitch", "max_roll"):
        t.add_row(
            f"max |{name[4:]}| p50/p90/p99/max [deg]",
            " / ".join(f"{s[f'{name}_p{q}_deg']:.2f}" for q in (50, 90, 99, 100)),
        )
    t.add_row(
        "time: load / sweep+compile / picture [s]",
        f"{load_s:.1f} / {total_s:.1f} / {plot_s:.1f}",
    )
    console.print(t)
    console.print(f"wrote {parquet}" + (f" and {out / 'sweep.png'}" if png else ""))
