"""The Ray engine's tests (tests/ray_cases.py), run in a child pytest.

Ray's driver ends its whole process when its local raylet dies (seen once on a 2-core machine,
during the worker-death case), which would end this test session without a summary. In a
child, such an end fails one test here instead; a child that ends without any pytest summary
(that exit, not a test failure) is retried once.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip(
    "ray", reason='Ray is not installed (pip install "warp-terrain[ray]"): no Ray engine tests'
)

CASES = Path(__file__).with_name("ray_cases.py")


def run_cases() -> subprocess.CompletedProcess:
    command = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(CASES)]
    return subprocess.run(command, capture_output=True, text=True, timeout=600)


def has_summary(proc: subprocess.CompletedProcess) -> bool:
    return any(word in proc.stdout for word in (" passed", " failed", " error"))


def test_ray_engine_cases():
    proc = run_cases()
    if proc.returncode != 0 and not has_summary(proc):  # the driver quit: retry once
        proc = run_cases()
    assert proc.returncode == 0, proc.stdout[-6000:] + proc.stderr[-3000:]
    assert "5 passed" in proc.stdout, proc.stdout[-2000:]
