"""results/README.md lists every committed result file, each with a command that exists."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).parents[1]
RESULTS = ROOT / "results"
ROW = re.compile(r"^\| `(?P<file>[^`]+)` \|.*\| `(?P<command>.+)` \|$")


def index() -> dict[str, str]:
    """``{file: command}`` from the table of results/README.md."""
    rows = (ROW.match(line) for line in (RESULTS / "README.md").read_text().splitlines())
    return {row["file"]: row["command"] for row in rows if row}


def test_every_result_file_is_listed_and_every_listed_file_exists():
    committed = {
        str(path.relative_to(RESULTS))
        for path in RESULTS.rglob("*")
        if path.is_file()
        and path.name != "README.md"
        and "raw" not in path.relative_to(RESULTS).parts
    }
    listed = set(index())
    assert not committed - listed, f"add these to results/README.md: {sorted(committed - listed)}"
    assert not listed - committed, (
        f"listed in results/README.md, missing: {sorted(listed - committed)}"
    )


def test_each_listed_command_runs_something_that_exists():
    for file, command in index().items():
        assert re.search(r"\b(python|evoplan)\b", command), f"{file}: {command!r} runs nothing"
        for script in re.findall(r"\bbenchmarks/[\w/]+\.py\b", command):
            assert (ROOT / script).is_file(), f"results/README.md: {file}: {script} does not exist"
