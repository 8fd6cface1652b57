"""CrowdNav-v0 and the crowd-world parts other envs build on.

- :mod:`~evoplan_gym.envs.crowdnav.env`: :class:`CrowdNavEnv` (``evoplan/CrowdNav-v0``) and its
  config; the module docstring documents the observation, actions, signals and metrics;
- :mod:`~evoplan_gym.envs.crowdnav.robot` (differential-drive kinematics),
  :mod:`~evoplan_gym.envs.crowdnav.crowd` (social force), :mod:`~evoplan_gym.envs.crowdnav.sensing`
  (rays and signals), :mod:`~evoplan_gym.envs.crowdnav.layout` and
  :mod:`~evoplan_gym.envs.crowdnav.navgrid` (geodesic fields): shared by the Factory and
  multi-robot worlds, each usable without the env and for N robots at once;
- :mod:`~evoplan_gym.envs.crowdnav.episodes` (the shipped splits) and
  :mod:`~evoplan_gym.envs.crowdnav.episode_generation` (how they were made);
- :mod:`~evoplan_gym.envs.crowdnav.render`: the top-down view.
"""

from evoplan_gym._lazy import lazy_exports

__all__ = ["COLLISION_CAUSES", "CrowdNavConfig", "CrowdNavEnv", "RewardConfig"]

__getattr__, __dir__ = lazy_exports(__name__, dict.fromkeys(__all__, f"{__name__}.env"))
