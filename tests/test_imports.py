"""What importing evoplan-gym costs: the CLI and the STL layer load no heavy library, and the env
ids are registered whichever of gymnasium and evoplan_gym is imported first.

Each check runs in a fresh interpreter (this one has long loaded everything), from the
repository root so that it imports this checkout.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from evoplan_gym.envs import ENV_IDS

ROOT = Path(__file__).parents[1]
#: Seconds of import each (gymnasium's, the planner's, the LLM client's...), none needed to start.
HEAVY = ("gymnasium", "torch", "openai", "unified_planning", "numba", "highway_env")


def run_python(code: str) -> object:
    """Run ``code`` in a fresh interpreter in ROOT; it prints one JSON value as its last line."""
    result = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=False
    )
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout.splitlines()[-1])


def heavy_loaded_by(code: str) -> list[str]:
    """The HEAVY packages in ``sys.modules`` once ``code`` has run."""
    loaded = run_python(
        f"{code}\nimport json, sys\n"
        f"print(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r}))))"
    )
    assert isinstance(loaded, list)
    return loaded


@pytest.mark.parametrize(
    "argv",
    [["--help"], ["stl", "show", "G(x <= 1)"], ["plan", "--help"], ["blocksworld", "--help"]],
    ids=" ".join,
)
def test_cli_loads_no_heavy_library(argv):
    """`python -m evoplan_gym.cli ARGV` (the `evoplan` command) imports none of HEAVY."""
    code = (
        "import contextlib, io, runpy, sys\n"
        f"sys.argv = ['evoplan', *{argv!r}]\n"
        "try:\n"
        "    with contextlib.redirect_stdout(io.StringIO()):\n"
        "        runpy.run_module('evoplan_gym.cli', run_name='__main__', alter_sys=True)\n"
        "except SystemExit as stop:\n"
        "    assert stop.code == 0, stop.code"
    )
    assert heavy_loaded_by(code) == []


@pytest.mark.parametrize(
    "module",
    [
        "evoplan_gym",
        "evoplan_gym.stl",
        "evoplan_gym.planner",
        "evoplan_gym.wrappers",
        "evoplan_gym.llm",
    ],
)
def test_package_import_loads_no_heavy_library(module):
    assert heavy_loaded_by(f"import {module}") == []


@pytest.mark.parametrize(
    "imports",
    [
        "import gymnasium as gym\nimport evoplan_gym",
        "import evoplan_gym\nimport gymnasium as gym",
        "import evoplan_gym.stl\nimport gymnasium as gym",
        "from gymnasium import envs\nimport evoplan_gym\nimport gymnasium as gym",
    ],
    ids=["gymnasium-first", "evoplan_gym-first", "stl-first", "gymnasium-submodule-first"],
)
def test_ids_are_registered_in_either_import_order(imports):
    code = (
        f"{imports}\nimport json\n"
        "print(json.dumps(sorted(i for i in gym.registry if i.startswith('evoplan/'))))"
    )
    assert run_python(code) == sorted(ENV_IDS)
