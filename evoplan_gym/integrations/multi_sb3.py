"""SB3 on ``multi_crowdnav_v0`` by parameter sharing: every robot is one slot of a vector env.

SuperSuit turns the PettingZoo parallel env into a vector env whose slots are the agents
(``pettingzoo_env_to_vec_env_v1``), so one SB3 policy learns from every robot's experience and
drives each of them. A robot that finished keeps its slot with zero observations and rewards
until the episode ends (``black_death_v3``): SB3 needs a fixed number of slots. SuperSuit's own
SB3 wrapper calls ``seed()`` on a vector env that no longer has one (SB3 >= 2 seeds on the next
``reset``); :func:`sb3_vec_env` wraps it so that ``PPO(..., seed=0)`` works and is reproducible.

Example::

    from stable_baselines3 import PPO
    from evoplan_gym.envs import multi_crowdnav_v0
    from evoplan_gym.integrations.multi_sb3 import sb3_vec_env

    venv = sb3_vec_env(multi_crowdnav_v0.parallel_env(num_robots=4))
    model = PPO("MlpPolicy", venv, seed=0).learn(10_000)
    model.save("multi_ppo.zip")  # acts on one robot's observation: load_policy("multi_ppo.zip")
"""

from __future__ import annotations

from typing import Any

from evoplan_gym.extras import require

__all__ = ["sb3_vec_env"]


def sb3_vec_env(env: Any, num_vec_envs: int = 1) -> Any:
    """An SB3 ``VecEnv`` of ``num_vec_envs`` copies of the parallel ``env``, one slot per agent
    (``num_vec_envs * len(env.possible_agents)`` slots), stepped in this process."""
    ss = require("supersuit", "multiagent", "SB3 training on multi_crowdnav_v0")
    wrappers = require(
        "supersuit.vector.sb3_vector_wrapper", "multiagent", "SB3 training on multi_crowdnav_v0"
    )

    class SeededSB3VecEnv(wrappers.SB3VecEnvWrapper):  # type: ignore[misc, name-defined]
        """SuperSuit's SB3 wrapper, seeding on the next reset as SB3 >= 2 vector envs do."""

        def __init__(self, venv: Any) -> None:
            super().__init__(venv)
            self._next_seed: int | None = None

        def seed(self, seed: int | None = None) -> list[int | None]:
            self._next_seed = seed
            return [seed] * self.num_envs

        def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
            if seed is not None:
                self._next_seed = seed
            observations, self.reset_infos = self.venv.reset(seed=self._next_seed)
            self._next_seed = None
            return observations

    markov = ss.pettingzoo_env_to_vec_env_v1(ss.black_death_v3(env))
    concat = ss.concat_vec_envs_v1(markov, num_vec_envs, num_cpus=0, base_class="gymnasium")
    return SeededSB3VecEnv(concat)
