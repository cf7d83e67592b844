"""What the convergence studies in scripts/ share: their --resolution argument (resolutions,
each twice the one before) and their section of a docs/ page. They import it from beside
them (scripts/ is on sys.path when a script there runs)."""
from __future__ import annotations

import argparse
import math
from pathlib import Path

# docs/ACCURACY.md's (and ACCURACY_CPU.md's) section that scripts/exact_study.py writes; the
# rest of those pages is scripts/accuracy_study.py's, which keeps this section when it rewrites
EXACT_BEGIN = "<!-- exact cases: scripts/exact_study.py --report -->"
EXACT_END = "<!-- end of exact cases -->"


def doubling_resolutions(ap: argparse.ArgumentParser, text: str, count: int,
                         exactly: bool = True) -> list[int]:
    """``text``'s comma-separated resolutions; ``count`` of them (``exactly`` False: at least
    that many), each twice the one before, else the parser's error (exit 2)."""
    try:
        res = [int(v) for v in text.split(",")]
    except ValueError:
        ap.error(f"--resolution must be integers separated by commas, got {text!r}")
    words = "three" if count == 3 else str(count)
    if (len(res) != count if exactly else len(res) < count) \
            or any(b != 2 * a for a, b in zip(res, res[1:])):
        ap.error(f"--resolution needs {'' if exactly else 'at least '}{words}, each twice the "
                 f"one before; got {res}")
    return res


def write_section(page: Path, begin: str, end: str, new: str,
                  before: str | None = "## The quasi-2D dam break") -> None:
    """``new`` (itself from ``begin`` to ``end``) in place of the page's section; where the
    page has none, before the heading ``before``, or at the end where that is missing (or
    None)."""
    text = page.read_text() if page.exists() else ""
    if begin in text:
        head, rest = text.split(begin, 1)
        text = head + new + rest.split(end, 1)[1]
    else:
        text = text.replace(before, new + "\n\n" + before, 1) if before and before in text \
            else text + "\n" + new + "\n"
    page.write_text(text)


def section(page: Path, begin: str, end: str) -> str:
    """The page's section from ``begin`` to ``end`` (both kept), "" where it has none."""
    text = page.read_text() if page.exists() else ""
    if begin not in text or end not in text.split(begin, 1)[1]:
        return ""
    return begin + text.split(begin, 1)[1].split(end, 1)[0] + end


def pareto_front(points, cost, error) -> list:
    """The points no other is both cheaper and more accurate than (``cost(p)``,
    ``error(p)``), cheapest first."""
    front, best = [], math.inf
    for p in sorted(points, key=lambda q: (cost(q), error(q))):
        if error(p) < best:
            front.append(p)
            best = error(p)
    return front
