"""Factory-v0: a warehouse floor with workers, built from CrowdNav's robot, crowd and sensing.

:mod:`~evoplan_gym.envs.factory.warehouse` is the floor, its roadmap, stations, missions and
PDDL; :mod:`~evoplan_gym.envs.factory.env` the Gymnasium env; and
:mod:`~evoplan_gym.envs.factory.navigation` the global and local planners that ground a roadmap
move into time-stamped waypoints and its predicted signal trace.
"""
