"""Record Driving-v0 reference outputs (obs, rewards, signals, scores, predictions) to a pickle."""

import os
import pickle
import sys
import time

sys.path.insert(0, os.getcwd())
import gymnasium as gym
import numpy as np

import evoplan_gym
from evoplan_gym.policies.driving_drivers import ExpertDriver, LapseDriver

assert evoplan_gym.__file__.startswith(os.getcwd()), evoplan_gym.__file__

CONFIGS = {
    "single": {"layout": "single", "split": "eval"},
    "grid_train": {"layout": "grid", "split": "train"},
    "single_peds": {"layout": "single", "split": "eval", "pedestrians": True},
    "grid_peds_dense": {
        "layout": "grid",
        "split": "eval",
        "pedestrians": True,
        "traffic_density": 2.0,
        "terminate_on_collision": False,
    },
    "single_nolights": {
        "layout": "single",
        "split": "train",
        "traffic_lights": False,
        "scoring": False,
    },
    "fast": {
        "layout": "grid",
        "split": "eval",
        "simulation_frequency": 5,
        "decision_period": 5,
        "max_vehicles": 15,
    },
    "peds_noscore": {
        "layout": "single",
        "split": "eval",
        "pedestrians": True,
        "scoring": False,
        "terminate_on_collision": False,
    },
}
DRIVERS = ("expert", "lapse", "random", "cycle")
CYCLE = (0, 1, 1, 0, 1, 2, 1, 1, 3, 0)


def episode(cfg_name, driver_name, route_id, seed):
    env = gym.make("evoplan/Driving-v0", config=CONFIGS[cfg_name])
    base = env.unwrapped
    rng = np.random.default_rng(seed + 100)
    if driver_name == "expert":
        driver = ExpertDriver(env)
    elif driver_name == "lapse":
        driver = LapseDriver(seed=seed)
    obs, info = env.reset(seed=seed, options={"route_id": route_id})
    if driver_name in ("expert", "lapse"):
        driver.reset(seed=seed)
    rec = {
        "reset": (obs.tobytes(), dict(info["signals"]), info["route_id"]),
        "steps": [],
        "pred": [],
    }
    t = 0
    done = False
    while not done:
        if t % 7 == 3:
            plans = rng.integers(0, 4, size=(6, 4))
            pred = base.predict_signals(plans)
            rec["pred"].append((t, plans.tobytes(), {k: v.tobytes() for k, v in pred.items()}))
        if driver_name in ("expert", "lapse"):
            a = driver(obs, info)
        elif driver_name == "random":
            a = int(rng.integers(4))
        else:
            a = CYCLE[t % len(CYCLE)]
        obs, reward, term, trunc, info = env.step(a)
        step = {
            "action": int(a),
            "obs": obs.tobytes(),
            "reward": reward,
            "term": term,
            "trunc": trunc,
            "signals": list(info["signals"].items()),
            "rewards": list(info["rewards"].items()),
            "keyword": info["keyword"],
            "metrics": sorted(info["episode_metrics"].items())
            if "episode_metrics" in info
            else None,
            "time": base.time,
            "progress": base.progress,
            "counts": sorted(base._score.counts.items()),
        }
        rec["steps"].append(step)
        t += 1
        done = term or trunc
    rec["final_metrics"] = sorted(base.episode_metrics().items())
    return rec


def main(out):
    episodes = {}
    start = time.time()
    jobs = []
    for ci, cfg in enumerate(CONFIGS):
        for di, drv in enumerate(DRIVERS):
            for route_id in ((ci + di) % 4, 4 + (ci * 7 + di * 3) % 36):
                jobs.append((cfg, drv, route_id, 11 * ci + 3 * di + route_id))
    for job in jobs:
        episodes[job] = episode(*job)
        print(job, len(episodes[job]["steps"]), f"{time.time() - start:.0f}s", flush=True)
    with open(out, "wb") as f:
        pickle.dump(episodes, f)


if __name__ == "__main__":
    main(sys.argv[1])
