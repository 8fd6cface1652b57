"""A fixed amount of Driving-v0 work (for instruction counts): 200 decisions of the fast config."""

import sys

tree, config = sys.argv[1], sys.argv[2]
sys.path.insert(0, tree)
import gymnasium as gym  # noqa: E402  (after the tree goes first on sys.path)

import evoplan_gym  # noqa: E402, F401  (registers the envs)

base = {"split": "eval", "terminate_on_collision": False}
configs = {
    "single": {**base, "layout": "single"},
    "fast": {
        **base,
        "layout": "single",
        "simulation_frequency": 5,
        "decision_period": 5,
        "max_vehicles": 15,
    },
    "none": None,
}
if configs[config] is not None:
    env = gym.make("evoplan/Driving-v0", config=configs[config])
    CYCLE = (0, 1, 1, 0, 1, 2, 1, 1)
    env.reset(seed=0)
    route = 0
    for t in range(int(sys.argv[3])):
        _, _, te, tr, _ = env.step(CYCLE[t % 8])
        if te or tr:
            route += 1
            env.reset(seed=route, options={"route_id": route % 40})
else:
    env = gym.make("evoplan/Driving-v0", config=base)
    env.reset(seed=0)
