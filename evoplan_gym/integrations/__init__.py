"""Glue to third-party training libraries, each behind its own extra.

- :mod:`evoplan_gym.integrations.sb3` (``pip install "evoplan-gym[sb3]"``): the shield's policy
  prior from an SB3 model in the main process, and which action enters SB3's rollout buffer.
"""
