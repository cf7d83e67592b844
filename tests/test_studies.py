"""scripts/studies.py, what the dam-break studies share: their section of a docs/ page
(put before its heading the first time, replaced after) and the --resolution check."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "scripts"))  # as when one runs
import studies  # noqa: E402

BEGIN, END = "<!-- s: begin -->", "<!-- s: end -->"


def test_the_section_goes_before_the_heading_then_replaces_itself(tmp_path):
    page = tmp_path / "SPH.md"
    page.write_text("# SPH\n\n## The quasi-2D dam break\nbody\n")
    studies.write_section(page, BEGIN, END, f"{BEGIN}\nfirst\n{END}")
    assert page.read_text() == (f"# SPH\n\n{BEGIN}\nfirst\n{END}\n\n"
                                "## The quasi-2D dam break\nbody\n")
    studies.write_section(page, BEGIN, END, f"{BEGIN}\nsecond\n{END}")
    assert page.read_text() == (f"# SPH\n\n{BEGIN}\nsecond\n{END}\n\n"
                                "## The quasi-2D dam break\nbody\n")


def test_without_the_heading_or_the_page_the_section_ends_it(tmp_path):
    page = tmp_path / "new.md"
    studies.write_section(page, BEGIN, END, f"{BEGIN}\nx\n{END}")
    assert page.read_text() == f"\n{BEGIN}\nx\n{END}\n"
    page.write_text("# Other\n")
    studies.write_section(page, BEGIN, END, f"{BEGIN}\ny\n{END}", before="## Missing")
    assert page.read_text() == f"# Other\n\n{BEGIN}\ny\n{END}\n"


@pytest.mark.parametrize("text, exactly, said", [
    ("10,20,x", True, "--resolution must be integers separated by commas, got '10,20,x'"),
    ("10,20", True, "--resolution needs three, each twice the one before; got [10, 20]"),
    ("10,20,40,80", True, "needs three, each twice the one before; got [10, 20, 40, 80]"),
    ("10,30,60", False, "needs at least three, each twice the one before; got [10, 30, 60]")])
def test_bad_resolutions_get_one_line_and_exit_2(capsys, text, exactly, said):
    with pytest.raises(SystemExit) as stop:
        studies.doubling_resolutions(argparse.ArgumentParser(), text, 3, exactly)
    assert stop.value.code == 2 and said in capsys.readouterr().err


def test_good_resolutions_are_read():
    ap = argparse.ArgumentParser()
    assert studies.doubling_resolutions(ap, "60,120,240", 3) == [60, 120, 240]
    got = studies.doubling_resolutions(ap, "40,80,160,320", 3, exactly=False)
    assert got == [40, 80, 160, 320]
