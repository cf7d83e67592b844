"""Writing a script's section into a docs/ page: the text between the script's BEGIN and END
markers replaced, or, on the first run, put before a heading (or at the page's end). The
studies import it from beside them (scripts/ is on sys.path when a script there runs)."""
from __future__ import annotations

from pathlib import Path


def write_section(page: Path, begin: str, end: str, new: str,
                  before: str = "## The quasi-2D dam break") -> None:
    """``new`` (itself from ``begin`` to ``end``) in place of the page's section; where the
    page has none, before the heading ``before``, or at the end where that is missing too."""
    text = page.read_text() if page.exists() else ""
    if begin in text:
        head, rest = text.split(begin, 1)
        text = head + new + rest.split(end, 1)[1]
    else:
        text = text.replace(before, new + "\n\n" + before, 1) if before in text \
            else text + "\n" + new + "\n"
    page.write_text(text)
