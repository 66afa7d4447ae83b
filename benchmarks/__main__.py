"""The benchmark runner: ``python -m benchmarks NAME [NAME ...] [options]`` (see README.md).

python -m benchmarks --list
python -m benchmarks evaluate sweep --device cpu --quick
python -m benchmarks all --device cuda:0 --out results/bench.jsonl
python -m benchmarks evaluate sweep --quick --baseline main     # before/after, interleaved
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import suite


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m benchmarks",
        description="Run warp_terrain's benchmarks; every number is one record "
        "(benchmark, metric, value, unit, device, params, git revision).",
    )
    p.add_argument("names", nargs="*", metavar="NAME", help="benchmarks to run, or 'all'")
    p.add_argument("--list", action="store_true", help="list the benchmarks and exit")
    p.add_argument("--device", default=None, help="cpu, cuda:0, ... (default: Warp's preferred)")
    p.add_argument("--quick", action="store_true", help="small sizes (~1 min on 2 cores)")
    p.add_argument(
        "-p",
        "--param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="set a benchmark parameter (lists comma-separated: -p workers=1,4,16)",
    )
    p.add_argument(
        "--out", type=Path, default=None, help="append the records to this JSON-lines file"
    )
    p.add_argument("--quiet", action="store_true", help="no tables (progress still on stderr)")
    p.add_argument(
        "--baseline",
        default=None,
        metavar="REV",
        help="also run on this git revision (or checkout directory), interleaved; report ratios",
    )
    p.add_argument("--rounds", type=int, default=3, help="--baseline: rounds of A B (default 3)")
    p.add_argument(
        "--max-slowdown",
        type=float,
        default=None,
        metavar="FRACTION",
        help="--baseline: exit 1 if a rate or time is worse than the baseline by more (0.05 = 5%%)",
    )
    p.add_argument(
        "--lib", type=Path, default=None, help=argparse.SUPPRESS
    )  # import warp_terrain from this checkout (what --baseline's child runs use)
    return p


def list_benchmarks() -> str:
    width = max(len(b.name) for b in suite.BENCHMARKS)
    lines = [
        f"{b.name:{width}s}  {b.description}" + ("  [host CPU]" if b.cpu_only else "")
        for b in suite.BENCHMARKS
    ]
    return "\n".join(lines)


def parse_overrides(items: list[str]) -> dict[str, str]:
    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise SystemExit(f"-p {item!r}: expected KEY=VALUE")
        out[key.strip()] = value.strip()
    return out


def main(argv: list[str] | None = None) -> int:
    a = parser().parse_args(argv)
    if a.list:
        print(list_benchmarks())
        return 0
    if not a.names:
        parser().error("name at least one benchmark (or 'all'); --list lists them")
    chosen = suite.check_names(a.names)
    overrides = parse_overrides(a.param)
    if a.rounds < 1:
        raise SystemExit(f"--rounds must be >= 1, got {a.rounds}")
    if a.baseline is not None:
        from .baseline import run_baseline

        args = [b.name for b in chosen] + [f"-p{k}={v}" for k, v in overrides.items()]
        args += ["--device", a.device] if a.device else []
        args += ["--quick"] if a.quick else []
        return run_baseline(a.baseline, args, a.rounds, a.out, a.max_slowdown)
    root = suite.use_library(a.lib)
    suite.check_overrides(chosen, a.device, overrides)
    revision = suite.git_revision(root)
    return suite.run_suite(chosen, a.device, a.quick, overrides, revision, a.out, a.quiet)


if __name__ == "__main__":
    sys.exit(main())
