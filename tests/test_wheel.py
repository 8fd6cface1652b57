"""A non-editable install carries what the package finds by name: the built wheel, installed
into a fresh folder and imported from another working directory, loads the shipped formulas,
shield configs, episodes, eval subsets and policy checkpoints."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from evoplan_gym.data import DATA_DIR, shipped_names

ROOT = Path(__file__).parents[1]
PIP = (sys.executable, "-m", "pip")

CHECK = """
import sys
from pathlib import Path
import gymnasium as gym
import evoplan_gym
from evoplan_gym.data import shipped_names
from evoplan_gym.eval.episodes import catalogue, load_subset
from evoplan_gym.formula_file import as_formula
from evoplan_gym.wrappers import ShieldWrapper
assert Path(evoplan_gym.__file__).is_relative_to(sys.argv[1]), evoplan_gym.__file__
for name in shipped_names("formulas"):
    as_formula(name)
env = gym.make("evoplan/CrowdNav-v0")
shield = ShieldWrapper.from_config(env, "crowdnav")
shield.reset(seed=0)
shield.step(0)
from evoplan_gym.policies import load_policy
load_policy("crowdnav-ppo", env)
val = gym.make("evoplan/CrowdNav-v0", config={"split": "val_unseen"})
assert len(load_subset("val_unseen_60", catalogue(val))) == 60
print(len(shipped_names("formulas")), len(shipped_names("shield")), "ok")
"""


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run(
        [*PIP, "wheel", "--no-deps", "--no-build-isolation", "-q", str(ROOT), "-w", str(out)],
        check=True,
        capture_output=True,
    )
    (path,) = out.glob("*.whl")
    return path


def test_the_wheel_holds_every_shipped_file(wheel: Path) -> None:
    names = set(zipfile.ZipFile(wheel).namelist())
    for kind in ("formulas", "shield"):
        for path in (DATA_DIR / kind).iterdir():
            if path.suffix in (".stl", ".yaml"):
                assert f"evoplan_gym/data/{kind}/{path.name}" in names
    for folder in ("envs/crowdnav/data", "eval/subsets", "policies/checkpoints"):
        shipped = [p for p in (ROOT / "evoplan_gym" / folder).iterdir() if p.is_file()]
        shipped = [p for p in shipped if p.suffix not in (".py", ".pyc")]
        assert shipped, folder
        for path in shipped:
            assert f"evoplan_gym/{folder}/{path.name}" in names, path


def test_an_installed_wheel_finds_shipped_files_by_name(wheel: Path, tmp_path: Path) -> None:
    site = tmp_path / "site"
    subprocess.run(
        [*PIP, "install", "--no-deps", "-q", "--target", str(site), str(wheel)],
        check=True,
        capture_output=True,
    )
    run = subprocess.run(
        [sys.executable, "-c", CHECK, str(site)],
        cwd=tmp_path,
        env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stderr
    expected = f"{len(shipped_names('formulas'))} {len(shipped_names('shield'))} ok"
    assert run.stdout.strip().endswith(expected)
