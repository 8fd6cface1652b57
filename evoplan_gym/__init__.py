"""evoplan-gym: Gymnasium benchmarks and STL safety shields for neuro-symbolic robot planning.

Importing the package registers its Gymnasium ids (``evoplan/CrowdNav-v0``, ...).
"""

from .envs import register_envs

__version__ = "0.1.0"

register_envs()
