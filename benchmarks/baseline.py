"""Before/after in one run: the same benchmarks on a baseline revision and on the working tree.

``python -m benchmarks evaluate sweep --baseline REV`` exports REV's files with ``git archive``
into a temporary directory (no worktree is registered in the repository, nothing to build: a
checkout imports from its root, see warp_terrain/__init__.py), then runs the benchmarks in
child processes, alternating baseline and working tree (A B A B ...), each child importing
warp_terrain from its own tree (``--lib``) and measuring with *this* tree's benchmark code.
Reports the median over rounds of each side and the ratio working / baseline.
"""

from __future__ import annotations

import json
import shutil
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .suite import (
    REPO_ROOT,
    Record,
    append_jsonl,
    format_params,
    format_value,
    markdown_table,
    read_jsonl,
)

#: Runs one side: (checkout root, runner arguments) -> that child's records as dicts.
SideRunner = Callable[[Path, list[str]], list[dict[str, Any]]]


def export_revision(rev: str, repo: Path = REPO_ROOT, into: Path | None = None) -> Path:
    """A directory holding the files of ``rev`` (a commit-ish of ``repo``, or a directory that
    already holds a checkout, returned as is). Exports are kept per commit and reused."""
    if Path(rev).is_dir():
        return Path(rev).resolve()
    try:
        sha = subprocess.run(
            ["git", "-C", str(repo), "rev-parse", "--verify", f"{rev}^{{commit}}"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError) as e:
        raise SystemExit(
            f"--baseline {rev!r}: not a commit of {repo} and not a directory ({e})"
        ) from e
    base = into or Path(tempfile.gettempdir()) / "warp_terrain_baseline"
    dest = base / sha
    if (dest / ".bench_revision").is_file():
        return dest
    part = base / f"{sha}.part"
    shutil.rmtree(part, ignore_errors=True)
    part.mkdir(parents=True)
    archive = subprocess.Popen(["git", "-C", str(repo), "archive", sha], stdout=subprocess.PIPE)
    subprocess.run(["tar", "-x", "-C", str(part)], stdin=archive.stdout, check=True)
    if archive.wait() != 0:
        raise SystemExit(f"git archive {sha} failed (exit {archive.returncode})")
    (part / ".bench_revision").write_text(sha[:12] + "\n")
    shutil.rmtree(dest, ignore_errors=True)
    part.rename(dest)
    return dest


def run_child(root: Path, args: list[str]) -> list[dict[str, Any]]:
    """``python -m benchmarks ARGS --lib ROOT`` in a child process; its records."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "records.jsonl"
        cmd = [sys.executable, "-m", "benchmarks", *args, "--lib", str(root), "--quiet"]
        done = subprocess.run(
            [*cmd, "--out", str(out)], cwd=REPO_ROOT, capture_output=True, text=True
        )
        if done.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} exited {done.returncode}:\n{done.stderr[-4000:]}")
        return read_jsonl(out) if out.exists() else []


def interleave(
    sides: list[tuple[str, Path]],
    args: list[str],
    rounds: int,
    runner: SideRunner = run_child,
    log: Callable[[str], None] = lambda s: print(s, file=sys.stderr, flush=True),
) -> list[dict[str, Any]]:
    """``rounds`` rounds of every side in turn (A B A B ...); each record gains its ``side``
    and ``round``."""
    rows: list[dict[str, Any]] = []
    for r in range(rounds):
        for side, root in sides:
            got = runner(root, args)
            if not got:
                raise SystemExit(f"round {r + 1}, {side} ({root}): no records (all skipped?)")
            log(f"round {r + 1}/{rounds} {side}: {len(got)} records")
            rows += [{**row, "side": side, "round": r} for row in got]
    return rows


def _key(row: dict[str, Any]) -> tuple:
    return (row["benchmark"], row["metric"], row["unit"], json.dumps(row["params"], sort_keys=True))


def worse_by(unit: str, ratio: float) -> float:
    """How much worse the working tree is (0.05 = 5%; negative: better), for rates (``*/s``)
    and times (``s``, ``ms``); 0 for units with no better direction."""
    if unit.endswith("/s"):
        return 1.0 - ratio
    if unit in ("s", "ms"):
        return ratio - 1.0
    return 0.0


def compare(rows: list[dict[str, Any]]) -> list[Record]:
    """One ratio record (working / baseline of the medians over rounds) per measured number."""
    groups: dict[tuple, dict[str, list[dict]]] = {}
    for row in rows:
        groups.setdefault(_key(row), {}).setdefault(row["side"], []).append(row)
    out = []
    for (benchmark, metric, unit, _), by_side in groups.items():
        if set(by_side) != {"baseline", "working"}:
            continue  # measured on one side only (a benchmark the baseline lacks)
        medians = {s: statistics.median(r["value"] for r in v) for s, v in by_side.items()}
        spreads = {
            s: (max(r["value"] for r in v) - min(r["value"] for r in v)) / medians[s]
            if medians[s]
            else 0.0
            for s, v in by_side.items()
        }
        ref, base = by_side["working"][0], by_side["baseline"][0]
        ratio = medians["working"] / medians["baseline"] if medians["baseline"] else float("nan")
        out.append(
            Record(
                benchmark=benchmark,
                metric=f"{metric}: working / baseline",
                value=ratio,
                unit="ratio",
                device=ref["device"],
                params=ref["params"],
                git_revision=f"{ref['git_revision']} vs {base['git_revision']}",
                date=ref.get("date", ""),
                warp=ref.get("warp", ""),
                extra={
                    "unit_compared": unit,
                    "baseline": medians["baseline"],
                    "working": medians["working"],
                    "baseline_spread": spreads["baseline"],
                    "working_spread": spreads["working"],
                    "rounds": len(by_side["working"]),
                },
            )
        )
    return out


def print_comparison(ratios: list[Record], file=None) -> None:
    file = file or sys.stdout
    if not ratios:
        print("nothing measured on both sides", file=file)
        return
    first = ratios[0]
    print(f"\n## working tree vs baseline ({first.git_revision}) on {first.device}\n", file=file)
    rows = []
    for r in ratios:
        e = r.extra
        rows.append(
            [
                r.benchmark,
                r.metric.removesuffix(": working / baseline"),
                e["unit_compared"],
                f"{format_value(e['baseline'], r.extra['unit_compared'])} "
                f"(±{e['baseline_spread']:.1%})",
                f"{format_value(e['working'], r.extra['unit_compared'])} "
                f"(±{e['working_spread']:.1%})",
                f"{r.value:.3f}",
                format_params(r.params),
            ]
        )
    header = ["benchmark", "metric", "unit", "baseline", "working", "working/baseline", "params"]
    print(markdown_table(header, rows), file=file)
    print(
        f"\nmedians over {first.extra['rounds']} rounds each (A B A B ...); ± is the range "
        "over rounds / median",
        file=file,
        flush=True,
    )
    noisy = [r for r in ratios if noisy_ratio(r)]
    for r in noisy:
        print(
            f"NOISE: {r.benchmark} {r.metric}: a side's range over rounds exceeds the "
            "difference; more --rounds, or a quieter machine",
            file=file,
        )


def noisy_ratio(r: Record) -> bool:
    """True when either side's spread over rounds is larger than the change measured."""
    return max(r.extra["baseline_spread"], r.extra["working_spread"]) > abs(r.value - 1.0)


def run_baseline(
    baseline: str,
    args: list[str],
    rounds: int,
    out: Path | None,
    max_slowdown: float | None,
    runner: SideRunner = run_child,
) -> int:
    """The ``--baseline`` mode; 1 if a number got worse by more than ``max_slowdown``."""
    base_root = export_revision(baseline)
    rows = interleave([("baseline", base_root), ("working", REPO_ROOT)], args, rounds, runner)
    ratios = compare(rows)
    print_comparison(ratios)
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        with out.open("a") as f:
            for row in rows:
                f.write(json.dumps(row) + "\n")
        append_jsonl(out, ratios)
    if max_slowdown is None:
        return 0
    worse = [r for r in ratios if worse_by(r.extra["unit_compared"], r.value) > max_slowdown]
    for r in worse:
        print(
            f"WORSE by more than {max_slowdown:.0%}: {r.benchmark} {r.metric} = {r.value:.3f}",
            file=sys.stderr,
        )
    return 1 if worse else 0
