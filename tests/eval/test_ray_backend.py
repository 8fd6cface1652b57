"""``--backend ray``: the records of a local run, resume after kill -9 and Ctrl-C, clear errors.

One local Ray with 2 CPUs serves the whole module (starting one takes seconds); the CLI runs
join it through ``--ray-address``, as a run on a cluster would.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import ray

from evoplan_gym.eval.records import read_records
from evoplan_gym.eval.runner import Condition, EvalConfig, condition_from_config, run_eval

ROOT = Path(__file__).parents[2]
SHIELD, FORMULA = ROOT / "configs/shield/crowdnav.yaml", ROOT / "configs/formulas/paper_scand.stl"
#: Enough episodes that both interruptions land midway even on a loaded machine.
EPISODES = 12
GREEDY = Condition("evoplan/CrowdNav-v0", {"split": "val_unseen"}, "crowdnav-greedy")


@pytest.fixture(scope="module")
def ray_address() -> Iterator[str]:
    """A local Ray with 2 CPUs for this module's tests; its address, for the CLI runs."""
    context = ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield context.address_info["address"]
    ray.shutdown()


def _stable(records: list[dict]) -> list[dict]:
    """Records without their wall-clock time, the one field allowed to differ between runs."""
    return [{k: v for k, v in r.items() if k != "wall_s"} for r in records]


def test_a_ray_run_writes_the_records_of_a_local_run(tmp_path: Path, ray_address: str) -> None:
    """50 short episodes over the layouts (the shield's counters: the test below)."""
    condition = Condition(
        GREEDY.env_id, {**GREEDY.env_config, "max_episode_steps": 40}, "crowdnav-greedy"
    )
    local = run_eval(condition, tmp_path / "local.jsonl", episodes=50, progress=False)
    remote = run_eval(condition, tmp_path / "ray.jsonl", episodes=50, backend="ray", progress=False)
    assert (remote.ran, remote.selected) == (50, 50)
    assert len({r["stratum"] for r in remote.records}) > 1  # spread over layouts
    assert _stable(read_records(tmp_path / "ray.jsonl")) == _stable(local.records)
    again = run_eval(condition, tmp_path / "ray.jsonl", episodes=50, backend="ray", progress=False)
    assert (again.ran, again.resumed) == (0, 50)
    one = run_eval(  # one episode at a time: the same again
        condition, tmp_path / "one.jsonl", episodes=50, backend="ray", workers=1, progress=False
    )
    assert _stable(one.records) == _stable(local.records)


def _cli(out: Path, address: str) -> list[str]:
    """12 STOP-shielded episodes of 80 steps as Ray tasks on the module's Ray."""
    return [
        sys.executable, "-m", "evoplan_gym.cli", "eval", "--env", "crowdnav",
        "--env-config", '{"max_episode_steps": 80}', "--policy", "crowdnav-greedy",
        "--shield", str(SHIELD), "--shield-baseline", "stop", "--formula", str(FORMULA),
        "--episodes", str(EPISODES), "--out", str(out),
        "--backend", "ray", "--ray-address", address,
    ]  # fmt: skip


def _interrupt(cmd: list[str], out: Path, how: signal.Signals, after: int) -> tuple[int, str]:
    """Start ``cmd``, send ``how`` once ``after`` records are in, wait for it to end."""
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    while not (out.exists() and out.read_bytes().count(b"\n") >= after):
        assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
        time.sleep(0.02)
    os.kill(proc.pid, how)
    stdout, stderr = proc.communicate(timeout=120)
    return proc.returncode, stdout.decode() + stderr.decode()


def test_a_killed_ray_run_resumes_with_no_episode_lost_or_doubled(
    tmp_path: Path, ray_address: str
) -> None:
    """kill -9 of the driver after the first record, Ctrl-C (exit 130) after the next: the
    rest then runs, and the file equals a local uninterrupted run's, bar wall times."""
    out = tmp_path / "run.jsonl"
    cmd = _cli(out, ray_address)
    _interrupt(cmd, out, signal.SIGKILL, after=1)
    killed = len(read_records(out))
    code, output = _interrupt(cmd, out, signal.SIGINT, after=killed + 1)
    assert code == 130, output
    assert "rerun the same command to resume" in output
    done = len(read_records(out))
    assert 1 <= killed < done < EPISODES, "the runs were not interrupted midway"
    config = EvalConfig(
        env="crowdnav",
        policy="crowdnav-greedy",
        out=out,
        env_config={"max_episode_steps": 80},
        shield=SHIELD,
        shield_baseline="stop",
        formula=str(FORMULA),
    )
    condition = condition_from_config(config)
    rest = run_eval(condition, out, episodes=EPISODES, backend="ray", progress=False)
    assert (rest.ran, rest.resumed) == (EPISODES - done, done)
    straight = run_eval(condition, tmp_path / "straight.jsonl", episodes=EPISODES, progress=False)
    assert _stable(read_records(out)) == _stable(straight.records)


def test_bad_backend_settings_are_clear_errors(tmp_path: Path, ray_address: str) -> None:
    with pytest.raises(ValueError, match="--ray-address is the Ray cluster to run on"):
        run_eval(GREEDY, tmp_path / "a.jsonl", episodes=1, address="auto", progress=False)
    with pytest.raises(ValueError, match="this process already runs Ray"):
        run_eval(
            GREEDY,
            tmp_path / "b.jsonl",
            episodes=1,
            backend="ray",
            address=ray_address,
            progress=False,
        )
    with pytest.raises(ValueError, match="--backend must be local or ray, got 'dask'"):
        run_eval(GREEDY, tmp_path / "c.jsonl", episodes=1, backend="dask", progress=False)  # type: ignore[arg-type]


def test_without_the_extra_the_error_names_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` now fails as if absent
    with pytest.raises(ModuleNotFoundError) as missing:
        run_eval(GREEDY, tmp_path / "a.jsonl", episodes=2, backend="ray", progress=False)
    assert str(missing.value) == (
        "evoplan eval --backend ray needs 'ray', which comes with the ray extra: "
        "python -m pip install 'evoplan-gym[ray]'"
    )


def test_importing_the_eval_package_and_backend_loads_no_ray() -> None:
    code = (
        "import sys, evoplan_gym.eval, evoplan_gym.eval.runner, evoplan_gym.eval.ray_backend\n"
        "print('ray' in sys.modules)"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    assert result.stdout.strip() == "False"
