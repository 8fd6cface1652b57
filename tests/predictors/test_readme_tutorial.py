"""The README's "Shield any Gymnasium env" tutorial runs as written (and is under 15 lines)."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

README = Path(__file__).parents[2] / "README.md"


def tutorial() -> str:
    """The first python block of the README section "Shield any Gymnasium env"."""
    section = README.read_text().split("## Shield any Gymnasium env", 1)[1].split("\n## ", 1)[0]
    match = re.search(r"```python\n(.*?)```", section, re.S)
    assert match, "the section has no python block"
    return match.group(1)


def test_the_tutorial_shields_a_stock_highway_agent() -> None:
    code = tutorial()
    assert len([line for line in code.splitlines() if line.strip()]) < 15
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, str(README), "exec"), {})
    lines = out.getvalue().splitlines()
    assert len(lines) == 3
    # Seed 0: FASTER (3) closes in on the lead; the shield substitutes another action.
    assert any(not line.startswith("3 -> 3 ") for line in lines), lines
