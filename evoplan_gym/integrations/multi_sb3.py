"""SB3 on ``multi_crowdnav_v0`` by parameter sharing: every robot is one slot of a vector env.

SuperSuit turns the PettingZoo parallel env into a vector env whose slots are the agents
(``pettingzoo_env_to_vec_env_v1``), so one SB3 policy learns from every robot's experience and
drives each of them. SB3 needs a fixed number of slots, so a robot that finished keeps its
slot with zero observations and rewards until the last robot is done, when the episode ends for
every slot (SuperSuit's ``black_death_v3`` would do this, but 3.11.0 ends the episode only when
every agent is terminated *and* truncated at once, so with robots finishing at different steps
it never resets; :class:`_FixedSlots` is the few lines it needs). SuperSuit's SB3 wrapper also
calls ``seed()`` on a vector env that no longer has one (SB3 >= 2 seeds on the next ``reset``);
:func:`sb3_vec_env` fixes that so that ``PPO(..., seed=0)`` runs and reproduces.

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

import numpy as np

from evoplan_gym.extras import require

__all__ = ["sb3_vec_env"]


def _fixed_slots(env: Any) -> Any:
    """``env`` with every possible agent in every step until the last one is done."""
    wrappers = require("pettingzoo.utils", "multiagent", "SB3 training on multi_crowdnav_v0")

    class _FixedSlots(wrappers.BaseParallelWrapper):  # type: ignore[name-defined]
        def __init__(self, env: Any) -> None:
            super().__init__(env)
            self.agents: list[str] = []

        def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
            observations, infos = self.env.reset(seed=seed, options=options)
            self.agents = list(self.env.possible_agents)
            return observations, infos

        def step(self, actions: dict[str, Any]) -> Any:
            running = {agent: actions[agent] for agent in self.env.agents}
            observations, rewards, terminations, truncations, infos = self.env.step(running)
            over = not self.env.agents
            for agent in self.agents:
                if agent not in observations:
                    observations[agent] = np.zeros_like(self.observation_space(agent).low)
                    rewards[agent], infos[agent] = 0.0, {}
                terminations[agent] = over and terminations.get(agent, True)
                truncations[agent] = over and truncations.get(agent, False)
            if over:
                self.agents = []
            return observations, rewards, terminations, truncations, infos

    return _FixedSlots(env)


def sb3_vec_env(env: Any, num_vec_envs: int = 1) -> Any:
    """An SB3 ``VecEnv`` of ``num_vec_envs`` copies of the parallel ``env``, one slot per agent
    (``num_vec_envs * len(env.possible_agents)`` slots), stepped in this process."""
    ss = require("supersuit", "multiagent", "SB3 training on multi_crowdnav_v0")
    wrappers = require(
        "supersuit.vector.sb3_vector_wrapper", "multiagent", "SB3 training on multi_crowdnav_v0"
    )

    class SeededSB3VecEnv(wrappers.SB3VecEnvWrapper):  # type: ignore[name-defined]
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

    markov = ss.pettingzoo_env_to_vec_env_v1(_fixed_slots(env))
    concat = ss.concat_vec_envs_v1(markov, num_vec_envs, num_cpus=0, base_class="gymnasium")
    return SeededSB3VecEnv(concat)
