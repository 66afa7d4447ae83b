"""The README's Python examples run as written, and its two set-up commands stay in sync."""

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_python_examples_run():
    blocks = python_blocks()
    assert blocks, "README has no python example"
    for code in blocks:
        exec(compile(code, "README.md", "exec"), {})


def test_readme_names_the_ci_test_command():
    text = README.read_text()
    assert 'pip install ".[test]" && python -m pytest -q' in text
    ci = (README.parent / ".ci" / "run").read_text()
    assert 'pip install -q ".[test]"' in ci and "python -m pytest -q" in ci
    assert "pip install . && warp-terrain sweep" in text


def test_docs_spec_is_the_shared_spec():
    """docs/spec.md is the project's copy of ../shared/SPEC.md; they change together."""
    shared = README.parent.parent / "shared" / "SPEC.md"
    if not shared.exists():
        import pytest

        pytest.skip("no ../shared/SPEC.md beside this checkout")
    assert (README.parent / "docs" / "spec.md").read_text() == shared.read_text()


def test_readme_figures_are_results_md_figures():
    """README's performance figures are copies of benchmarks/RESULTS.md's keyed spans
    (``python -m benchmarks.readme_figures`` makes them so; issue #23: they had gone stale)."""
    from benchmarks import readme_figures as rf

    readme, results = README.read_text(), rf.RESULTS.read_text()
    assert rf.differences(readme, results) == []
    keys = rf.spans(readme, "README.md")
    assert {"sweep-default-cpu", "map-rate-cpu", "headline"} <= set(keys)
    # the check sees an edited figure, and the script puts RESULTS.md's back
    stale = readme.replace(keys["map-rate-cpu"], "0.6–0.75 M cell-headings/s")
    assert rf.differences(stale, results) == [
        f"README.md's 'map-rate-cpu' is '0.6–0.75 M cell-headings/s', RESULTS.md says "
        f"{keys['map-rate-cpu']!r}"
    ]
    assert rf.updated(stale, results) == readme
    assert rf.differences(readme + "<!-- readme:nowhere -->1 s<!-- /readme -->", results)
