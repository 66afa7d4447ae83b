"""README.md's performance figures, copied from benchmarks/RESULTS.md (one source for each).

RESULTS.md holds every figure README.md quotes as a keyed span::

    <!-- readme:sweep-default-cpu -->about 6 s on ...<!-- /readme -->

README.md holds the same markers around its copy. ``python -m benchmarks.readme_figures``
rewrites README's copies from RESULTS.md; ``--check`` only reports the differences (exit code
1 if there are any); tests/test_readme.py fails while they differ. So a new measurement goes
into RESULTS.md (with how and where it was measured) and README follows by this script.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README, RESULTS = ROOT / "README.md", ROOT / "benchmarks" / "RESULTS.md"
#: A keyed span: ``<!-- readme:KEY -->TEXT<!-- /readme -->`` (TEXT may span lines).
SPAN = re.compile(r"<!-- readme:([a-z0-9-]+) -->(.*?)<!-- /readme -->", re.S)


def spans(text: str, where: str) -> dict[str, str]:
    """The keyed spans of ``text``: key -> TEXT; ValueError on a key given twice."""
    found: dict[str, str] = {}
    for key, body in SPAN.findall(text):
        if key in found and found[key] != body:
            raise ValueError(f"{where}: figure {key!r} is given twice, differently")
        found[key] = body
    return found


def differences(readme: str, results: str) -> list[str]:
    """What README's figures get wrong against RESULTS.md's, one line each (none: in step)."""
    ours, source = spans(readme, "README.md"), spans(results, "RESULTS.md")
    out = [
        f"README.md quotes {k!r}, which RESULTS.md does not hold" for k in ours if k not in source
    ]
    out += [f"README.md's {k!r} is {v!r}, RESULTS.md says {source[k]!r}"
            for k, v in ours.items() if k in source and v != source[k]]  # fmt: skip
    return out


def updated(readme: str, results: str) -> str:
    """``readme`` with every keyed span replaced by RESULTS.md's (KeyError naming a key
    RESULTS.md lacks)."""
    source = spans(results, "RESULTS.md")

    def copy(m: re.Match) -> str:
        if m.group(1) not in source:
            raise KeyError(f"RESULTS.md holds no figure {m.group(1)!r}")
        return f"<!-- readme:{m.group(1)} -->{source[m.group(1)]}<!-- /readme -->"

    return SPAN.sub(copy, readme)


def main(argv: list[str]) -> int:
    readme, results = README.read_text(encoding="utf-8"), RESULTS.read_text(encoding="utf-8")
    if "--check" in argv:
        wrong = differences(readme, results)
        print("\n".join(wrong) or "README.md's figures are RESULTS.md's")
        return 1 if wrong else 0
    new = updated(readme, results)
    if new != readme:
        README.write_text(new, encoding="utf-8")
    print(f"README.md: {len(spans(new, 'README.md'))} figures from RESULTS.md")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
