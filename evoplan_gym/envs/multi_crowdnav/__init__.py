"""multi_crowdnav_v0: N robots in a CrowdNav world, as a PettingZoo env (the ``multiagent`` extra).

Imported as ``from evoplan_gym.envs import multi_crowdnav_v0`` (PettingZoo's naming), which
loads this package, and PettingZoo with it, on first use only:

- :func:`parallel_env` (``num_robots=4, config=None, render_mode=None``): the ``ParallelEnv``;
- :func:`env`: the AEC form (PettingZoo's ``parallel_to_aec``);
- :class:`~evoplan_gym.envs.multi_crowdnav.env.MultiCrowdNavEnv`: the class, documented there.
"""

from evoplan_gym.envs.multi_crowdnav.env import MultiCrowdNavEnv, env, parallel_env

raw_env = MultiCrowdNavEnv
__all__ = ["MultiCrowdNavEnv", "env", "parallel_env", "raw_env"]
