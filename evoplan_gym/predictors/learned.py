"""LearnedPredictor: shield an env that cannot be copied, with a model learned from rollouts.

A small torch MLP maps (the signals now, the observation, a K-step action plan) to the signals
after each of the K steps. :func:`fit_signal_model` collects seeded rollouts of random plans,
trains it and reports its error on held-out episodes; :class:`LearnedPredictor` wraps the env
and answers ``predict_signals`` with it. It is approximate: pair it with the shield's conformal
margin, and measure it with :func:`~evoplan_gym.predictors.measure_prediction_error`.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from evoplan_gym.atomic_io import atomic_open

__all__ = ["LearnedPredictor", "SignalModel", "fit_signal_model"]

_Float = npt.NDArray[np.float64]


@dataclass
class SignalModel:
    """The trained MLP and everything needed to use it (normalisation, names, sizes)."""

    names: tuple[str, ...]
    safe_action: int
    horizon: int
    n_actions: int
    obs_dim: int
    state: dict[str, Any]  # the torch state dict plus the normalisation arrays
    hidden: int

    def _network(self) -> Any:
        import torch

        net = _mlp(
            self.obs_dim + len(self.names) + self.horizon * self.n_actions,
            self.hidden,
            self.horizon * len(self.names),
        )
        net.load_state_dict({k: v for k, v in self.state.items() if not k.startswith("norm_")})
        net.eval()
        return net.to(torch.float64)

    def features(self, signals: _Float, obs: _Float, plans: npt.NDArray[np.int64]) -> _Float:
        """Inputs ``(N, F)`` for the plans ``(N, K)`` from one state (signals and obs)."""
        onehot = np.eye(self.n_actions)[plans].reshape(len(plans), -1)
        state = np.concatenate([signals, obs.ravel()])
        return np.concatenate([np.broadcast_to(state, (len(plans), state.size)), onehot], axis=1)

    def predict(self, signals: _Float, obs: _Float, plans: npt.NDArray[np.int64]) -> _Float:
        """Predicted signals ``(N, K, S)`` for the plans ``(N, K)``."""
        import torch

        x = (self.features(signals, obs, plans) - self.state["norm_x_mean"]) / self.state[
            "norm_x_std"
        ]
        with torch.no_grad():
            y = self._net(torch.from_numpy(x)).numpy()
        y = y * self.state["norm_y_std"] + self.state["norm_y_mean"]
        return y.reshape(len(plans), self.horizon, len(self.names))

    @property
    def _net(self) -> Any:
        if not hasattr(self, "_cached_net"):
            self._cached_net = self._network()
        return self._cached_net

    def save(self, path: str | Path) -> Path:
        """Write the model to ``path`` (torch format), atomically."""
        import torch

        meta = {
            k: getattr(self, k)
            for k in ("names", "safe_action", "horizon", "n_actions", "obs_dim", "hidden")
        }
        with atomic_open(path, "wb") as handle:
            torch.save({"meta": meta, "state": self.state}, handle)
        return Path(path)

    @classmethod
    def load(cls, path: str | Path) -> SignalModel:
        """Read a model :meth:`save` wrote."""
        import torch

        data = torch.load(Path(path), weights_only=False)
        return cls(state=data["state"], **data["meta"])


def _mlp(inputs: int, hidden: int, outputs: int) -> Any:
    import torch

    return torch.nn.Sequential(
        torch.nn.Linear(inputs, hidden),
        torch.nn.Tanh(),
        torch.nn.Linear(hidden, hidden),
        torch.nn.Tanh(),
        torch.nn.Linear(hidden, outputs),
    )


def _signals(info: dict[str, Any], names: tuple[str, ...]) -> _Float:
    return np.array([float(info["signals"][name]) for name in names])


def fit_signal_model(
    env: gym.Env[Any, Any],
    *,
    signal_names: tuple[str, ...],
    safe_action: int,
    episodes: int = 50,
    horizon: int = 5,
    seed: int = 0,
    hidden: int = 128,
    epochs: int = 200,
    held_out: float = 0.2,
    progress: bool = True,
) -> tuple[SignalModel, dict[str, list[float]]]:
    """Collect ``episodes`` seeded rollouts of random K-step plans, train, report held-out error.

    Episode ``e`` starts with ``reset(seed=seed + e)``; the last ``held_out`` share of the
    episodes is not trained on. Returns the model and, per signal, the held-out median absolute
    error at each horizon step.
    """
    import torch

    space = env.action_space
    if not isinstance(space, gym.spaces.Discrete):
        raise TypeError(f"fit_signal_model: env.action_space must be Discrete, got {space!r}")
    sampler = copy.deepcopy(space)
    sampler.seed(seed)
    rows: list[tuple[int, _Float, _Float, list[int], _Float]] = []
    for episode in tqdm(range(episodes), desc="rollouts", disable=not progress):
        obs, info = env.reset(seed=seed + episode)
        done = False
        while not done:
            now, start_obs = _signals(info, signal_names), np.asarray(obs, np.float64).ravel()
            plan = [int(sampler.sample()) - int(space.start) for _ in range(horizon)]
            after = []
            for action in plan:
                obs, _, terminated, truncated, info = env.step(action + int(space.start))
                after.append(_signals(info, signal_names))
                done = terminated or truncated
                if done:
                    break
            if len(after) == horizon:
                rows.append((episode, now, start_obs, plan, np.stack(after)))
    if not rows:
        raise ValueError("fit_signal_model: no full K-step block was collected; raise episodes")
    model = SignalModel(
        signal_names, safe_action, horizon, int(space.n), rows[0][2].size, {}, hidden
    )
    x = np.stack([model.features(r[1], r[2], np.array([r[3]]))[0] for r in rows])
    y = np.stack([r[4].ravel() for r in rows])
    test = np.array([r[0] >= episodes * (1 - held_out) for r in rows])
    x_mean, x_std = x[~test].mean(0), x[~test].std(0) + 1e-8
    y_mean, y_std = y[~test].mean(0), y[~test].std(0) + 1e-8
    torch.manual_seed(seed)
    net = _mlp(x.shape[1], hidden, y.shape[1]).to(torch.float64)
    optimiser = torch.optim.Adam(net.parameters(), lr=1e-3)
    xt = torch.from_numpy((x[~test] - x_mean) / x_std)
    yt = torch.from_numpy((y[~test] - y_mean) / y_std)
    for _ in tqdm(range(epochs), desc="epochs", disable=not progress):
        optimiser.zero_grad()
        loss = torch.nn.functional.mse_loss(net(xt), yt)
        loss.backward()
        optimiser.step()
    model.state = {
        **net.state_dict(),
        "norm_x_mean": x_mean,
        "norm_x_std": x_std,
        "norm_y_mean": y_mean,
        "norm_y_std": y_std,
    }
    errors: dict[str, list[float]] = {}
    if test.any():
        kept = [row for row, held in zip(rows, test, strict=True) if held]
        predicted = np.stack([model.predict(r[1], r[2], np.array([r[3]]))[0] for r in kept])
        truth = np.stack([r[4] for r in kept])
        median = np.median(np.abs(predicted - truth), axis=0)  # (K, S)
        errors = {name: median[:, i].tolist() for i, name in enumerate(signal_names)}
    return model, errors


class LearnedPredictor(gym.Wrapper[Any, Any, Any, Any]):
    """Answer ``predict_signals`` with a :class:`SignalModel`; the env must report
    ``info["signals"]`` itself. Plans shorter than the model's horizon are padded with their
    last action (the extra steps' predictions are dropped); longer ones are refused."""

    def __init__(self, env: gym.Env[Any, Any], model: SignalModel) -> None:
        super().__init__(env)
        self.model = model
        self.signal_names: tuple[str, ...] = model.names
        self.safe_action: int = model.safe_action
        self._now: _Float | None = None
        self._obs: _Float | None = None

    def _remember(self, obs: Any, info: dict[str, Any]) -> None:
        self._now = _signals(info, self.signal_names)
        self._obs = np.asarray(obs, np.float64).ravel()

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset and remember the signals and observation the model starts from."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._remember(obs, info)
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step and remember the signals and observation the model starts from."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._remember(obs, info)
        return obs, reward, terminated, truncated, info

    def predict_signals(self, actions: npt.NDArray[np.integer[Any]]) -> dict[str, _Float]:
        """The model's signals ``(N, K)`` for the plans ``(N, K)``, K <= its horizon."""
        if self._now is None or self._obs is None:
            raise RuntimeError("LearnedPredictor: call reset() before predict_signals")
        plans = np.asarray(actions, np.int64) - int(self.env.action_space.start)  # type: ignore[attr-defined]
        k = plans.shape[1]
        if k > self.model.horizon:
            raise ValueError(
                f"LearnedPredictor: plans of {k} steps, the model predicts {self.model.horizon}; "
                f"refit with horizon={k} or shield with horizon<={self.model.horizon}"
            )
        padded = np.concatenate(
            [plans, np.repeat(plans[:, -1:], self.model.horizon - k, axis=1)], axis=1
        )
        y = self.model.predict(self._now, self._obs, padded)[:, :k]
        return {name: np.ascontiguousarray(y[:, :, i]) for i, name in enumerate(self.signal_names)}
