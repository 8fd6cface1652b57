"""LearnedPredictor: shield an env that cannot be copied, with a model learned from rollouts.

A small torch MLP maps (the last ``window`` signal samples, the observation, a K-step action
plan) to the signals after each of the K steps, as changes from the signals now. The window
carries what one sample cannot (how fast a pedestrian closes in). :func:`fit_signal_model` fits
it to rollouts, collected from the env or logged (:mod:`~evoplan_gym.predictors.rollouts`), and
reports its error on held-out episodes; :class:`LearnedPredictor` wraps the env and answers
``predict_signals`` with it. It is approximate: bound its predictions per signal
(:func:`calibrate_bounds`: a conformal quantile of its optimism, per horizon step and per band
of predicted value, so it is most cautious where it is most wrong, near contact), or pair it
with the shield's robustness margin (:func:`~evoplan_gym.wrappers.calibrate_shield`); measure it
with :func:`~evoplan_gym.predictors.measure_prediction_error`.
"""

from __future__ import annotations

import json
import math
import os
from collections import deque
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from evoplan_gym.atomic_io import atomic_open, atomic_write
from evoplan_gym.predictors.rollouts import Rollout, collect_rollouts
from evoplan_gym.stl import Formula

__all__ = [
    "FitReport",
    "LearnedPredictor",
    "SignalBounds",
    "SignalModel",
    "calibrate_bounds",
    "fit_signal_model",
    "safe_directions",
]

_Float = npt.NDArray[np.float64]
_Int = npt.NDArray[np.int64]


@dataclass
class SignalModel:
    """The trained MLP and everything needed to use it (normalisation, names, sizes).

    :param window: signal samples the model reads, the latest last (``1``: the signals now).
    :param obs_dim: length of the flattened observation it reads (0: none).
    :param obs_window: observations it reads, the latest last (2: also how they just moved).
    """

    names: tuple[str, ...]
    safe_action: int
    horizon: int
    n_actions: int
    obs_dim: int
    window: int
    obs_window: int
    hidden: int
    state: dict[str, Any]  # the torch state dict plus the normalisation arrays ("norm_*")

    @property
    def inputs(self) -> int:
        """Features per plan: the window, the observation and the one-hot plan."""
        signals, obs = self.window * len(self.names), self.obs_window * self.obs_dim
        return signals + obs + self.horizon * self.n_actions

    def features(self, history: _Float, obs: _Float, plans: _Int) -> _Float:
        """Inputs ``(M, F)`` for ``M`` samples: ``history`` ``(M, W, S)``, ``obs``
        ``(M, obs_window, D)`` and ``plans`` ``(M, K)`` (0-based action indices)."""
        onehot = np.eye(self.n_actions)[plans].reshape(len(plans), -1)
        m = len(plans)
        return np.concatenate([history.reshape(m, -1), obs.reshape(m, -1), onehot], axis=1)

    def predict(self, history: _Float, obs: _Float, plans: _Int) -> _Float:
        """Predicted signals ``(N, K, S)`` for the plans ``(N, K)`` from one state: the last
        ``window`` signal samples ``(W, S)`` and observations ``(obs_window, D)``."""
        wanted = (self.window, len(self.names)), (self.obs_window, self.obs_dim)
        if (history.shape, obs.shape) != wanted:
            raise ValueError(
                f"SignalModel.predict: history {history.shape} and obs {obs.shape}; the model "
                f"reads {wanted[0]} and {wanted[1]}"
            )
        n = len(plans)
        x = self.features(
            np.broadcast_to(history, (n, *history.shape)),
            np.broadcast_to(obs, (n, *obs.shape)),
            plans,
        )
        change = self._apply(x).reshape(n, self.horizon, len(self.names))
        return history[-1] + change

    def _apply(self, x: _Float) -> _Float:
        """The network on raw features: the signals' changes, de-normalised."""
        import torch

        s = self.state
        with torch.no_grad(), _one_thread():
            y = self._net(torch.from_numpy((x - s["norm_x_mean"]) / s["norm_x_std"])).numpy()
        return np.asarray(y * s["norm_y_std"] + s["norm_y_mean"], np.float64)

    @property
    def _net(self) -> Any:
        if not hasattr(self, "_cached_net"):
            import torch

            net = _mlp(self.inputs, self.hidden, self.horizon * len(self.names))
            net.load_state_dict({k: v for k, v in self.state.items() if not k.startswith("norm_")})
            self._cached_net = net.eval().to(torch.float64)
        return self._cached_net

    def save(self, path: str | Path) -> Path:
        """Write the model to ``path`` (torch format), atomically."""
        import torch

        meta = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "state"}
        with atomic_open(path, "wb") as handle:
            torch.save({"meta": meta, "state": self.state}, handle)
        return Path(path)

    @classmethod
    def load(cls, path: str | Path) -> SignalModel:
        """Read a model :meth:`save` wrote."""
        import torch

        data = torch.load(Path(path), weights_only=False)
        wanted = {f.name for f in fields(cls)} - {"state"}
        meta = dict(data.get("meta", {})) if isinstance(data, dict) else {}
        meta.setdefault("obs_window", 1)  # files saved before it was a setting read one
        if set(meta) != wanted:
            raise ValueError(
                f"{path}: not a SignalModel file of this version (meta keys {sorted(meta)}, "
                f"expected {sorted(wanted)}); refit it with fit_signal_model or evoplan "
                "fit-predictor"
            )
        return cls(state=data["state"], **meta)


@contextmanager
def _one_thread() -> Iterator[None]:
    """Run torch on one thread: the MLP and its batches are small, and on a loaded machine
    torch's thread pool costs more than it gives (a small CartPole fit here: 33 s against 10 s)."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _mlp(inputs: int, hidden: int, outputs: int) -> Any:
    import torch

    return torch.nn.Sequential(
        torch.nn.Linear(inputs, hidden),
        torch.nn.Tanh(),
        torch.nn.Linear(hidden, hidden),
        torch.nn.Tanh(),
        torch.nn.Linear(hidden, outputs),
    )


def _windows(signals: _Float, window: int) -> _Float:
    """``(T, W, S)``: for each sample, the ``window`` samples up to it, the first repeated
    before the episode's start (as :class:`LearnedPredictor` does after a reset)."""
    padded = np.concatenate([np.repeat(signals[:1], window - 1, axis=0), signals])
    return np.stack([padded[i : i + len(signals)] for i in range(window)], axis=1)


def _samples(
    rollout: Rollout, window: int, obs_window: int, horizon: int
) -> tuple[_Float, _Float, _Int, _Float]:
    """Every K-step block of a rollout: history, obs, plan and the K steps' signal changes."""
    steps = len(rollout.actions)
    count = steps - horizon + 1
    starts = np.arange(max(count, 0))
    ahead = starts[:, None] + np.arange(1, horizon + 1)
    history = _windows(rollout.signals, window)[starts]
    obs = _windows(rollout.obs, obs_window)[starts]
    plans = rollout.actions[starts[:, None] + np.arange(horizon)]
    change = rollout.signals[ahead] - rollout.signals[starts][:, None, :]
    return history, obs, plans, change


def _stack(
    model: SignalModel, chunk: Sequence[tuple[_Float, _Float, _Int, _Float]]
) -> tuple[_Float, _Float]:
    """The model's inputs ``(M, F)`` and targets ``(M, K * S)`` of a list of samples."""
    x = np.concatenate([model.features(h, o, p) for h, o, p, _ in chunk])
    y = np.concatenate([c.reshape(len(c), -1) for *_, c in chunk])
    return x, y


@dataclass(frozen=True)
class FitReport:
    """What :func:`fit_signal_model` measured on the held-out episodes: ``median[name][k]``
    and ``p90[name][k]`` of ``|predicted - logged|`` at horizon step ``k + 1``, and the same
    median for the baseline that holds every signal at its current value (``hold_median``)."""

    train_episodes: int
    held_out_episodes: int
    samples: int
    median: dict[str, list[float]]
    p90: dict[str, list[float]]
    hold_median: dict[str, list[float]]

    def table(self) -> str:
        """A markdown table: per signal, the median error per horizon step (model / hold)."""
        steps = range(len(next(iter(self.median.values()), [])))
        head = "| signal | " + " | ".join(f"k={k + 1} (model/hold)" for k in steps) + " |"
        rows = [head, "|" + " --- |" * (len(steps) + 1)]
        for name, median in self.median.items():
            hold = self.hold_median[name]
            rows.append(
                f"| {name} | " + " | ".join(f"{median[k]:.3g}/{hold[k]:.3g}" for k in steps) + " |"
            )
        return "\n".join(rows)


def fit_signal_model(
    source: gym.Env[Any, Any] | Sequence[Rollout],
    *,
    signal_names: Sequence[str] | None = None,
    safe_action: int | None = None,
    n_actions: int | None = None,
    horizon: int = 5,
    window: int = 4,
    use_obs: bool = True,
    obs_window: int = 1,
    episodes: int = 50,
    seed: int = 0,
    hidden: int = 128,
    epochs: int = 30,
    batch_size: int = 256,
    learning_rate: float = 1e-3,
    held_out: float = 0.2,
    progress: bool = True,
) -> tuple[SignalModel, FitReport]:
    """Fit a :class:`SignalModel` and report its error on held-out episodes.

    :param source: rollouts (:func:`~evoplan_gym.predictors.load_rollouts`, ...) or an env to
        collect ``episodes`` random-action rollouts from (episode ``e``: ``reset(seed=seed +
        e)``); an env also supplies ``signal_names``, ``safe_action`` and ``n_actions`` when it
        declares them.
    :param window: signal samples the model reads (the latest ``window``).
    :param use_obs: read the observation too (``False``: the signal window alone).
    :param obs_window: observations it reads (the latest ``obs_window``).
    :param held_out: the share of episodes (the last ones) not trained on, only reported on.
    :param epochs: passes over the training samples (minibatches of ``batch_size``, Adam, a
        Huber loss: clearances capped at the sensor range jump, and squared errors would let
        those jumps dominate).
    """
    import torch

    if isinstance(source, gym.Env):
        base = source.unwrapped
        signal_names = signal_names or getattr(base, "signal_names", None)
        safe_action = getattr(base, "safe_action", None) if safe_action is None else safe_action
        space = source.action_space
        if not isinstance(space, gym.spaces.Discrete):
            raise TypeError(f"fit_signal_model: action_space must be Discrete, got {space!r}")
        n_actions = int(space.n)
        if signal_names is None:
            raise ValueError("fit_signal_model: pass signal_names= (the env declares none)")
        rollouts: Sequence[Rollout] = collect_rollouts(
            source, tuple(signal_names), episodes, seed=seed, observations=use_obs,
            progress=progress,
        )  # fmt: skip
    else:
        rollouts = source
    if signal_names is None or safe_action is None or n_actions is None:
        raise ValueError(
            "fit_signal_model: signal_names, safe_action and n_actions are needed with rollouts"
        )
    names = tuple(signal_names)
    checked = (
        ("horizon", horizon),
        ("window", window),
        ("obs_window", obs_window),
        ("epochs", epochs),
    )
    for key, value in checked:
        if value < 1:
            raise ValueError(f"fit_signal_model: {key} must be >= 1, got {value}")
    if not 0 <= held_out < 1:
        raise ValueError(f"fit_signal_model: held_out must be in [0, 1), got {held_out}")
    if not rollouts:
        raise ValueError("fit_signal_model: no rollouts to fit")
    for rollout in rollouts:
        if rollout.signals.shape[1] != len(names):
            raise ValueError(
                f"rollout {rollout.episode_id!r} has {rollout.signals.shape[1]} signals, "
                f"expected {len(names)} ({', '.join(names)})"
            )
        bad = (rollout.actions < 0) | (rollout.actions >= n_actions)
        if bad.any():
            raise ValueError(
                f"rollout {rollout.episode_id!r}: action index {rollout.actions[bad][0]} is "
                f"outside 0..{n_actions - 1}"
            )
    obs_dim = rollouts[0].obs.shape[1] if use_obs else 0
    if use_obs and any(r.obs.shape[1] != obs_dim for r in rollouts):
        raise ValueError("fit_signal_model: rollouts have observations of different lengths")
    if not use_obs:
        rollouts = [replace(r, obs=r.obs[:, :0]) for r in rollouts]
    model = SignalModel(
        names, int(safe_action), horizon, n_actions, obs_dim, window, obs_window, hidden, {}
    )
    split = len(rollouts) - math.floor(len(rollouts) * held_out)
    parts = [_samples(r, window, obs_window, horizon) for r in rollouts]
    train, test = parts[:split], parts[split:]
    if not sum(len(p[2]) for p in train):
        raise ValueError(
            f"fit_signal_model: no training episode has {horizon} steps; collect more or "
            "longer episodes, or lower horizon"
        )

    x, y = _stack(model, train)
    x_mean, x_std = x.mean(0), x.std(0) + 1e-6
    y_mean, y_std = y.mean(0), y.std(0) + 1e-6
    torch.manual_seed(seed)
    net = _mlp(x.shape[1], hidden, y.shape[1]).to(torch.float64)
    optimiser = torch.optim.Adam(net.parameters(), lr=learning_rate)
    xt = torch.from_numpy((x - x_mean) / x_std)
    yt = torch.from_numpy((y - y_mean) / y_std)
    order = torch.Generator().manual_seed(seed)
    with _one_thread():
        for _ in tqdm(range(epochs), desc="epochs", disable=not progress):
            for batch in torch.randperm(len(xt), generator=order).split(batch_size):
                optimiser.zero_grad()
                torch.nn.functional.smooth_l1_loss(net(xt[batch]), yt[batch]).backward()
                optimiser.step()
    model.state = {
        **net.state_dict(),
        "norm_x_mean": x_mean,
        "norm_x_std": x_std,
        "norm_y_mean": y_mean,
        "norm_y_std": y_std,
    }
    median: dict[str, list[float]] = {}
    p90: dict[str, list[float]] = {}
    hold: dict[str, list[float]] = {}
    samples = sum(len(p[2]) for p in test)
    if samples:
        xs, ys = _stack(model, test)
        error = np.abs(model._apply(xs) - ys).reshape(samples, horizon, len(names))
        still = np.abs(ys).reshape(samples, horizon, len(names))  # holding: the change is 0
        for i, name in enumerate(names):
            median[name] = np.median(error[:, :, i], axis=0).tolist()
            p90[name] = np.quantile(error[:, :, i], 0.9, axis=0).tolist()
            hold[name] = np.median(still[:, :, i], axis=0).tolist()
    report = FitReport(split, len(rollouts) - split, samples, median, p90, hold)
    return model, report


def safe_directions(formula: Formula, gate: Sequence[str] = ()) -> dict[str, float]:
    """Which way each signal of ``formula`` is safe: ``+1`` where larger values satisfy its
    atoms (``x >= c``), ``-1`` where smaller ones do; the ``gate`` signals of an imminence gate
    (vetoes fire below their thresholds) count as ``+1``. A signal that the formula bounds both
    ways (or that a negation or an antecedent turns around) has no safe side and is left out."""
    from evoplan_gym.stl import Atom, Implies, Not

    seen: dict[str, set[float]] = {name: {1.0} for name in gate}

    def walk(node: Formula, polarity: float) -> None:
        if isinstance(node, Atom):
            seen.setdefault(node.signal, set()).add(polarity * node.sign)
        elif isinstance(node, Not):
            walk(node.child, -polarity)
        elif isinstance(node, Implies):
            walk(node.antecedent, -polarity)
            walk(node.consequent, polarity)
        else:
            for child in node.children():
                walk(child, polarity)

    walk(formula, 1.0)
    return {name: signs.pop() for name, signs in sorted(seen.items()) if len(signs) == 1}


@dataclass(frozen=True)
class SignalBounds:
    """Conformal bounds on a :class:`SignalModel`'s predictions, one signal at a time.

    For a signal whose safe side is ``direction[name]`` (:func:`safe_directions`), the model's
    optimism is ``direction * (predicted - actual)``; ``quantiles[name][k][b]`` is its
    ``1 - delta`` conformal quantile (floored at 0) among calibration samples at horizon step
    ``k + 1`` whose prediction falls in band ``b`` of ``edges[name][k]`` (the bands' inner
    edges, equal-count bands of the calibration predictions). :meth:`apply` moves each
    prediction that far towards the unsafe side, so the shield's gate and its robustness read
    the same cautious signal: with exchangeable data, the actual value is on the safe side of
    the bound with probability at least ``1 - delta`` in every band and step.
    """

    names: tuple[str, ...]  # the model's signal names, in its order
    horizon: int
    delta: float
    direction: dict[str, float]
    edges: dict[str, list[list[float]]]
    quantiles: dict[str, list[list[float]]]
    samples: int

    def apply(self, predicted: _Float) -> _Float:
        """Bounded signals ``(N, K, S)`` from the model's ``(N, K, S)``, ``K <= horizon``."""
        out = np.array(predicted, np.float64)
        for name, sign in self.direction.items():
            i = self.names.index(name)
            for k in range(out.shape[1]):
                band = np.searchsorted(self.edges[name][k], out[:, k, i], side="right")
                out[:, k, i] -= sign * np.asarray(self.quantiles[name][k])[band]
        return out

    def check(self, model: SignalModel) -> None:
        """Refuse bounds calibrated for a model with other signals or a shorter horizon."""
        if self.names != model.names or self.horizon < model.horizon:
            raise ValueError(
                f"SignalBounds: calibrated for signals {self.names} at horizon {self.horizon}; "
                f"the model predicts {model.names} at horizon {model.horizon}: recalibrate "
                "with calibrate_bounds(model, ...)"
            )

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the bounds as JSON, atomically."""
        record = {f.name: getattr(self, f.name) for f in fields(self)}
        return atomic_write(path, json.dumps(record, indent=1) + "\n")

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> SignalBounds:
        """Read bounds :meth:`save` wrote."""
        record = json.loads(Path(path).read_text())
        wanted = {f.name for f in fields(cls)}
        if not isinstance(record, dict) or set(record) != wanted:
            keys = sorted(record) if isinstance(record, dict) else type(record).__name__
            raise ValueError(
                f"{path}: not a SignalBounds file (keys {keys}, expected {sorted(wanted)}); "
                "write it with calibrate_bounds(...).save(path)"
            )
        return cls(**{**record, "names": tuple(record["names"])})


def calibrate_bounds(
    model: SignalModel,
    rollouts: Sequence[Rollout],
    direction: Mapping[str, float],
    *,
    delta: float = 0.1,
    bands: int = 4,
) -> SignalBounds:
    """Calibrate :class:`SignalBounds` of ``model`` on ``rollouts`` it was not fitted on.

    Every K-step block of every rollout is a sample (plan = the actions the rollout took), as
    in the fit. Collect the rollouts where the model will be used (e.g. under the shield it
    feeds: what the shield does changes the states it is asked about).

    :param direction: signal -> ``+1`` / ``-1``, its safe side (:func:`safe_directions`).
    :param bands: equal-count bands of predicted value per signal and step (``1``: one
        quantile per step); more bands follow the error where it depends on the value.
    """
    if not 0 < delta < 1:
        raise ValueError(f"calibrate_bounds: delta must be in (0, 1), got {delta!r}")
    if bands < 1:
        raise ValueError(f"calibrate_bounds: bands must be >= 1, got {bands!r}")
    unknown = sorted(set(direction) - set(model.names))
    if unknown:
        raise ValueError(
            f"calibrate_bounds: direction names {unknown}, which the model does not predict "
            f"({', '.join(model.names)})"
        )
    bad = {name: sign for name, sign in direction.items() if sign not in (1, -1)}
    if bad:
        raise ValueError(f"calibrate_bounds: directions must be +1 or -1, got {bad}")
    trimmed = [replace(r, obs=r.obs[:, : model.obs_dim]) for r in rollouts]
    parts = [_samples(r, model.window, model.obs_window, model.horizon) for r in trimmed]
    parts = [part for part in parts if len(part[2])]
    if not parts:
        raise ValueError(f"calibrate_bounds: no rollout has {model.horizon} steps")
    x, y = _stack(model, parts)
    shape = (len(x), model.horizon, len(model.names))
    predicted, actual = model._apply(x).reshape(shape), y.reshape(shape)
    now = np.concatenate([h[:, -1] for h, *_ in parts])  # (M, S): the signals at each start
    edges: dict[str, list[list[float]]] = {}
    quantiles: dict[str, list[list[float]]] = {}
    for name, sign in direction.items():
        i = model.names.index(name)
        edges[name], quantiles[name] = [], []
        for k in range(model.horizon):
            value = now[:, i] + predicted[:, k, i]  # band by the predicted signal, not its change
            optimism = sign * (predicted[:, k, i] - actual[:, k, i])
            inner = np.unique(np.quantile(value, np.arange(1, bands) / bands))
            band = np.searchsorted(inner, value, side="right")
            edges[name].append(inner.tolist())
            quantiles[name].append(
                [_conformal(optimism[band == b], delta) for b in range(len(inner) + 1)]
            )
    return SignalBounds(
        model.names, model.horizon, float(delta), dict(direction), edges, quantiles, len(x)
    )


def _conformal(scores: _Float, delta: float) -> float:
    """The split-conformal ``1 - delta`` quantile of ``scores``, floored at 0 (never optimistic);
    with too few samples for that level, their maximum."""
    if not len(scores):
        return 0.0
    level = min(1.0, math.ceil((len(scores) + 1) * (1 - delta)) / len(scores))
    return max(0.0, float(np.quantile(scores, level, method="higher")))


class LearnedPredictor(gym.Wrapper[Any, Any, Any, Any]):
    """Answer ``predict_signals`` with a :class:`SignalModel`; the env must report
    ``info["signals"]`` itself. Plans shorter than the model's horizon are padded with their
    last action (the extra steps' predictions are dropped); longer ones are refused.

    :param bounds: :class:`SignalBounds` (or its file) applied to every prediction.
    """

    def __init__(
        self,
        env: gym.Env[Any, Any],
        model: SignalModel,
        bounds: SignalBounds | str | os.PathLike[str] | None = None,
    ) -> None:
        super().__init__(env)
        self.model = model
        if bounds is not None and not isinstance(bounds, SignalBounds):
            bounds = SignalBounds.load(bounds)
        if bounds is not None:
            bounds.check(model)
        self.bounds = bounds
        self.signal_names: tuple[str, ...] = model.names
        self.safe_action: int = model.safe_action
        self._history: deque[_Float] = deque(maxlen=model.window)
        self._seen: deque[_Float] = deque(maxlen=model.obs_window)
        self._started = False

    def _remember(self, obs: Any, info: dict[str, Any], *, first: bool) -> None:
        now = np.array([float(info["signals"][name]) for name in self.signal_names])
        flat = np.asarray(obs, np.float64).ravel()
        if self.model.obs_dim and flat.size != self.model.obs_dim:
            raise ValueError(
                f"LearnedPredictor: the observation has {flat.size} values, the model was "
                f"fitted on {self.model.obs_dim}; refit it on this env"
            )
        flat = flat[: self.model.obs_dim]
        if first:
            self._history.extend([now] * self.model.window)
            self._seen.extend([flat] * self.model.obs_window)
            self._started = True
        self._history.append(now)
        self._seen.append(flat)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset and start the signal window the model reads."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._remember(obs, info, first=True)
        return obs, info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step and extend the signal window the model reads."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._remember(obs, info, first=False)
        return obs, reward, terminated, truncated, info

    def predict_signals(self, actions: npt.NDArray[np.integer[Any]]) -> dict[str, _Float]:
        """The model's signals ``(N, K)`` for the plans ``(N, K)``, K <= its horizon."""
        if not self._started:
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
        y = self.model.predict(np.stack(self._history), np.stack(self._seen), padded)[:, :k]
        if self.bounds is not None:
            y = self.bounds.apply(y)
        return {name: np.ascontiguousarray(y[:, :, i]) for i, name in enumerate(self.signal_names)}
