"""A small but real env implementing the SignalPredictor protocol, shared by the predictor,
shield and monitor tests."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

STOP, FORWARD, BACK = 0, 1, 2


class CorridorEnv(gym.Env[np.ndarray, int]):
    """A robot in a 1-D corridor [0, LENGTH] and an obstacle with a random-walk velocity.

    The episode ends when the robot hits the obstacle or leaves the corridor. The predictor
    models the robot exactly and the obstacle with constant velocity (the real one jitters).
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 (gymnasium's convention)
    signal_names = ("speed", "gap")
    safe_action = STOP
    LENGTH = 10.0  # m
    DT = 0.1  # s per step
    VELOCITY = np.array([0.0, 1.0, -1.0])  # m/s commanded by STOP, FORWARD, BACK
    MAX_OBSTACLE_SPEED = 0.5  # m/s
    OBSTACLE_JITTER = 0.1  # m/s, std of the obstacle's velocity change per step
    RADIUS = 0.3  # m: closer than this is a collision

    def __init__(self) -> None:
        self.action_space = spaces.Discrete(3)
        reach = 2 * self.DT * float(self.VELOCITY.max())
        u = self.MAX_OBSTACLE_SPEED
        self.observation_space = spaces.Box(
            low=np.array([-reach, -1.0, 0.0, -u], dtype=np.float32),
            high=np.array([self.LENGTH + reach, 1.0, self.LENGTH, u], dtype=np.float32),
            dtype=np.float32,
        )
        self._x = self._v = self._obstacle = self._obstacle_v = 0.0

    def _observation(self) -> np.ndarray:
        state = [self._x, self._v, self._obstacle, self._obstacle_v]
        return np.array(state, dtype=np.float32)

    def _signals(self) -> dict[str, Any]:
        return {"speed": abs(self._v), "gap": abs(self._obstacle - self._x)}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self._x, self._v = 1.0, 0.0
        self._obstacle = float(self.np_random.uniform(self.LENGTH / 2, self.LENGTH))
        u = self.MAX_OBSTACLE_SPEED
        self._obstacle_v = float(self.np_random.uniform(-u, u))
        return self._observation(), {"signals": self._signals()}

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self._v = float(self.VELOCITY[action])
        self._x += self._v * self.DT
        u = self.MAX_OBSTACLE_SPEED
        jitter = self.np_random.normal(0.0, self.OBSTACLE_JITTER)
        self._obstacle_v = float(np.clip(self._obstacle_v + jitter, -u, u))
        self._obstacle += self._obstacle_v * self.DT
        if not 0.0 <= self._obstacle <= self.LENGTH:  # bounce off the wall
            self._obstacle = float(np.clip(self._obstacle, 0.0, self.LENGTH))
            self._obstacle_v = -self._obstacle_v
        collided = abs(self._obstacle - self._x) < self.RADIUS
        left = not 0.0 <= self._x <= self.LENGTH
        reward = -10.0 if collided else self._v * self.DT
        return self._observation(), reward, collided or left, False, {"signals": self._signals()}

    def predict_signals(self, actions: np.ndarray) -> dict[str, np.ndarray]:
        v = self.VELOCITY[actions]  # (N, K)
        x = self._x + self.DT * np.cumsum(v, axis=1)
        k = np.arange(1, actions.shape[1] + 1)
        obstacle = self._obstacle + self._obstacle_v * self.DT * k  # constant velocity
        return {"speed": np.abs(v), "gap": np.abs(obstacle - x)}
