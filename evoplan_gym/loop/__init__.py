"""The constrained execution loop over Factory-v0: PDDL plan, grounded moves, STL checks, replans.

See :mod:`~evoplan_gym.loop.execution` (the loop), :mod:`~evoplan_gym.loop.sweep` (missions and
the crowd-density sweep) and :mod:`~evoplan_gym.loop.cli` (``evoplan loop``, ``evoplan
loop-sweep``).
"""
