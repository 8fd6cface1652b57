"""evoplan-gym: Gymnasium benchmarks and STL safety shields for neuro-symbolic robot planning.

Importing the package registers its Gymnasium ids (``evoplan/CrowdNav-v0``, ...) without
importing gymnasium: see :mod:`evoplan_gym.envs`.
"""

from evoplan_gym.envs import register_when_gymnasium_loads

__version__ = "0.1.0"

register_when_gymnasium_loads()
