"""The signal-predictor contract between an environment and the STL safety shield.

The shield (``ShieldWrapper``) vetoes an action when the STL formula is violated on the signals
the env is *predicted* to produce if that action is taken. It cannot step the real simulator to
find out (that would change the episode), so every shielded env provides a cheap model of its own
near future: the :class:`SignalPredictor` protocol. This module defines the protocol, finds it on
a wrapped env (:func:`find_signal_predictor`) and checks an implementation against the whole
contract (:func:`check_signal_predictor`), in the spirit of gymnasium's ``check_env``.
"""

from __future__ import annotations

import copy
import math
import numbers
from collections.abc import Callable, Mapping
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np
import numpy.typing as npt

__all__ = [
    "SignalPredictor",
    "SignalPredictorError",
    "check_signal_predictor",
    "find_signal_predictor",
]

_MEMBERS = ("signal_names", "safe_action", "predict_signals")
_DOCS = (
    "the evoplan_gym.predictor.SignalPredictor docstring and the README section "
    "'Bring your own env'"
)
_RANDOM_BATCH = 8
# Row independence is compared with a tolerance, not bitwise: a valid batched model (a matrix
# product, a SIMD kernel) may round differently for N rows than for one, whereas a real coupling
# between rows (batch statistics, reading another row) changes values far beyond these bounds.
_ROW_RTOL = 1e-6
_ROW_ATOL = 1e-9


@runtime_checkable
class SignalPredictor(Protocol):
    """What an env must provide to be shielded: its signals, and a model predicting them.

    The shield monitors an STL formula over *named signals* (e.g. ``always (gap > 0.5)``). At
    every step it asks the env: "if each of these N candidate action sequences of length K were
    executed from the current state, what would the signals be after each step?", evaluates the
    formula on each predicted trace and vetoes the candidates that violate it.

    **Members**

    ``signal_names: tuple[str, ...]``
        The non-empty tuple of distinct names the STL formulas may refer to. The env reports the
        *measured* value of each one in ``info["signals"]`` (a dict ``{name: float}``, every value
        a finite float) on every ``reset()`` and every ``step()``.

    ``safe_action: int``
        The action the STOP-on-veto baseline takes when every candidate is vetoed, usually
        "brake" or "stop". It must be in ``env.action_space``, which must be
        ``gymnasium.spaces.Discrete`` (the shield handles Discrete actions only).

    ``predict_signals(actions) -> dict[str, np.ndarray]``
        ``actions`` is an integer array of shape ``(N, K)``, ``N, K >= 1``: row ``i`` is one
        candidate plan, ``actions[i, k]`` the action taken ``k`` steps from now, each a value of
        ``env.action_space`` (its ``start`` offset included). Return a dict with exactly the
        names in ``signal_names``, each a float array of shape ``(N, K)`` where
        ``out[name][i, k]`` is the predicted value ``info["signals"][name]`` would have after the
        ``(k + 1)``-th step of plan ``i``. Every value must be finite: report a large finite
        distance rather than ``inf`` when nothing is in range.

    **Units and time.** Predictions use the same units as ``info["signals"]`` (SI is
    recommended: m, m/s, rad), because the formula's thresholds are written in those units; one
    index along ``K`` is one ``env.step()`` (the env's control period).

    **A model, not a simulation.** ``predict_signals`` is called every step with many
    candidates, so it should be a vectorised model of the near future, e.g. analytic robot
    kinematics plus constant-velocity humans or obstacles, not a deep copy of the simulator. It
    must be *pure*:

    - it does not change the env's state (no assignments to ``self.*``, no in-place updates of
      the env's arrays, no simulator stepping) and does not modify ``actions``;
    - it never draws from the env's RNG (``self.np_random``): that would change every later
      step of the episode;
    - it is deterministic: the same state and the same ``actions`` give bitwise the same result;
    - rows are independent: row ``i`` depends only on the state and ``actions[i]`` (no
      statistics over the batch, no reading of another row).

    The env itself must be deterministic under ``reset(seed=...)`` (draw all randomness from
    ``self.np_random``): :func:`check_signal_predictor` relies on it to detect side effects.

    **Example** (a 1-D corridor: a robot with speed commands and an obstacle)::

        class Corridor(gym.Env):
            signal_names = ("speed", "gap")
            safe_action = 0                             # STOP
            VELOCITY = np.array([0.0, 1.0, -1.0])       # m/s for STOP, FORWARD, BACK
            DT = 0.1                                    # s per step

            ...  # __init__, reset and step keep self._x, self._obstacle, self._obstacle_v and
                 # return info["signals"] = {"speed": float(abs(v)), "gap": float(abs(o - x))}

            def predict_signals(self, actions):
                v = self.VELOCITY[actions]                             # (N, K)
                x = self._x + self.DT * np.cumsum(v, axis=1)           # exact robot kinematics
                k = np.arange(1, actions.shape[1] + 1)                 # (K,)
                o = self._obstacle + self._obstacle_v * self.DT * k    # constant velocity
                return {"speed": np.abs(v), "gap": np.abs(o - x)}

    Validate an implementation with ``check_signal_predictor(env)``; the shield finds it on a
    wrapped env with :func:`find_signal_predictor`.
    """

    signal_names: tuple[str, ...]
    safe_action: int

    def predict_signals(
        self, actions: npt.NDArray[np.integer[Any]]
    ) -> dict[str, npt.NDArray[np.floating[Any]]]:
        """Predict each signal after each of the K steps of each of the N plans in ``actions``.

        :param actions: integer array of shape ``(N, K)``; row ``i`` is one candidate plan.
        :returns: ``{name: float array of shape (N, K)}`` for every name in ``signal_names``.
        """
        ...


class SignalPredictorError(AssertionError):
    """An env breaks the :class:`SignalPredictor` contract (raised by check_signal_predictor).

    It subclasses ``AssertionError``, like the failures of gymnasium's ``check_env``, so a test
    that calls the checker reports a failed check rather than a crash.
    """


def _error(problem: str, fix: str) -> SignalPredictorError:
    """Build the error with the problem, how to fix it, and where the contract is documented."""
    return SignalPredictorError(f"{problem}\nFix: {fix}\nSee {_DOCS}.")


def _layers(env: object) -> list[object]:
    """List ``env``'s wrapper stack from the outermost layer down to ``env.unwrapped``."""
    layers = [env]
    while isinstance(layers[-1], gym.Wrapper):
        layers.append(layers[-1].env)
    unwrapped = getattr(env, "unwrapped", env)
    if all(unwrapped is not layer for layer in layers):
        layers.append(unwrapped)
    return layers


def find_signal_predictor(env: gym.Env[Any, Any]) -> SignalPredictor:
    """Return the layer of a (possibly wrapped) env that implements :class:`SignalPredictor`.

    Gymnasium 1.x wrappers do not forward attribute access, so ``env.predict_signals`` fails on
    a wrapped env. This walks the stack from the outermost wrapper down to ``env.unwrapped`` and
    returns the first layer implementing the protocol, so a wrapper may override the env's
    predictor.

    :param env: an env, wrapped or not.
    :returns: the first layer implementing the protocol.
    :raises TypeError: no layer implements it; the message names the members that
        ``env.unwrapped`` lacks.
    """
    layers = _layers(env)
    for layer in layers:
        if isinstance(layer, SignalPredictor):
            return layer
    base = layers[-1]
    missing = [name for name in _MEMBERS if getattr(base, name, None) is None]
    stack = " -> ".join(type(layer).__name__ for layer in layers)
    raise TypeError(
        f"{type(base).__name__} does not implement the SignalPredictor protocol "
        f"(evoplan_gym.predictor.SignalPredictor): missing (or None): {', '.join(missing)}. "
        f"Searched the wrapper stack {stack}. Implement these members on your env (see {_DOCS}), "
        "then validate it with evoplan_gym.predictor.check_signal_predictor(env)."
    )


def _check_members(predictor: SignalPredictor) -> tuple[str, ...]:
    """Check the protocol members' types and return the signal names."""
    names = predictor.signal_names
    if not isinstance(names, tuple) or not all(isinstance(name, str) for name in names):
        raise _error(
            f"signal_names must be a tuple of str, got {names!r}.",
            "declare it as a tuple of names, e.g. signal_names = ('speed', 'gap').",
        )
    if not names:
        raise _error(
            "signal_names is empty.",
            "list the names of the signals your STL formulas use, e.g. ('speed', 'gap').",
        )
    duplicates = sorted({name for name in names if names.count(name) > 1})
    if duplicates:
        raise _error(
            f"signal_names lists {duplicates} more than once: {names!r}.",
            "list each signal name once.",
        )
    safe_action = predictor.safe_action
    if isinstance(safe_action, bool | np.bool_) or not isinstance(safe_action, int | np.integer):
        raise _error(
            f"safe_action must be an int, got {safe_action!r} ({type(safe_action).__name__}).",
            "set safe_action to the Discrete action that stops the robot, e.g. safe_action = 0.",
        )
    if not callable(predictor.predict_signals):
        raise _error(
            f"predict_signals is not callable: {predictor.predict_signals!r}.",
            "define predict_signals(self, actions) as a method.",
        )
    return names


def _check_action_space(env: gym.Env[Any, Any], safe_action: int) -> gym.spaces.Discrete:
    """Check that the actions are Discrete and that ``safe_action`` is one of them."""
    space = env.action_space
    if not isinstance(space, gym.spaces.Discrete):
        raise _error(
            f"env.action_space is {space!r}; the shield supports only gymnasium.spaces.Discrete.",
            "offer a few motion primitives as a Discrete action space (e.g. with an action "
            "wrapper mapping Discrete(n) to continuous commands, then implement the protocol on "
            "that wrapper).",
        )
    if not space.contains(safe_action):
        raise _error(
            f"safe_action={safe_action!r} is not in env.action_space ({space}).",
            f"set safe_action to one of the actions {space.start}..{space.start + space.n - 1}, "
            "usually the one that stops the robot.",
        )
    return space


def _check_info_signals(info: Any, names: tuple[str, ...], where: str) -> dict[str, Any]:
    """Check ``info["signals"]`` after ``where`` and return the values of ``names``."""
    fix = (
        "return info['signals'] = {name: float(value) for every name in signal_names} "
        "from both reset() and step()."
    )
    signals = info.get("signals") if isinstance(info, Mapping) else None
    if not isinstance(signals, Mapping):
        found = "missing" if signals is None else f"a {type(signals).__name__}, not a dict"
        raise _error(f"info['signals'] after {where} is {found}.", fix)
    missing = [name for name in names if name not in signals]
    if missing:
        raise _error(
            f"info['signals'] after {where} is missing {missing} (signal_names is {names!r}).",
            fix,
        )
    for name in names:
        value = signals[name]
        if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
            raise _error(
                f"info['signals'][{name!r}] after {where} is {value!r} "
                f"({type(value).__name__}); expected a float.",
                "report each signal as a plain number, e.g. float(value).",
            )
        if not math.isfinite(value):
            raise _error(
                f"info['signals'][{name!r}] after {where} is {value!r}; expected a finite float.",
                "report finite values: cap unbounded quantities (a large finite distance when "
                "nothing is in range) and guard divisions.",
            )
    return {name: signals[name] for name in names}


def _same(a: Any, b: Any) -> bool:
    """Bitwise equality of nested dicts, tuples, lists, arrays and scalars."""
    if isinstance(a, Mapping):
        return (
            isinstance(b, Mapping)
            and a.keys() == b.keys()
            and all(_same(a[key], b[key]) for key in a)
        )
    if isinstance(a, tuple | list):
        return (
            isinstance(b, tuple | list)
            and len(a) == len(b)
            and all(_same(x, y) for x, y in zip(a, b, strict=True))
        )
    return bool(np.array_equal(a, b))


def _predict(
    predictor: SignalPredictor,
    actions: npt.NDArray[np.int64],
    names: tuple[str, ...],
    label: str,
    rng_owner: gym.Env[Any, Any],
) -> dict[str, npt.NDArray[np.floating[Any]]]:
    """Call ``predict_signals`` and check its side effects and its output.

    :param actions: a valid ``(N, K)`` input; a copy is passed, so in-place writes are detected.
    :param label: describes ``actions`` in error messages.
    :param rng_owner: the env whose ``np_random`` must not advance.
    """
    argument = actions.copy()
    rng_state = rng_owner.np_random.bit_generator.state
    try:
        out = predictor.predict_signals(argument)
    except Exception as exc:
        raise _error(
            f"predict_signals raised on a valid input ({label}, dtype int64, values "
            f"{np.unique(actions).tolist()}): {type(exc).__name__}: {exc}",
            "accept any integer array of shape (N, K) with N, K >= 1 whose entries are actions "
            "of env.action_space.",
        ) from exc
    if not np.array_equal(argument, actions):
        raise _error(
            f"predict_signals modified its `actions` argument in place ({label}).",
            "treat `actions` as read-only; copy it before changing it.",
        )
    if not _same(rng_state, rng_owner.np_random.bit_generator.state):
        raise _error(
            f"predict_signals drew from the env's random number generator ({label}): "
            "env.unwrapped.np_random advanced, which changes every later step of the episode.",
            "predict deterministically from the current state (e.g. constant-velocity "
            "obstacles); never use self.np_random in predict_signals.",
        )
    if not isinstance(out, Mapping):
        raise _error(
            f"predict_signals returned a {type(out).__name__} ({label}); expected a dict.",
            "return {name: array of shape (N, K) for name in self.signal_names}.",
        )
    missing = [name for name in names if name not in out]
    extra = sorted(repr(key) for key in out if key not in names)
    if missing or extra:
        raise _error(
            f"predict_signals returned the wrong signal names ({label}): missing {missing}, "
            f"extra [{', '.join(extra)}]; signal_names is {names!r}.",
            "return exactly the names in signal_names: add the missing ones, and drop the extra "
            "ones or add them to signal_names (and to info['signals']).",
        )
    for name in names:
        value = out[name]
        where = f"predict_signals(actions)[{name!r}] ({label})"
        if not isinstance(value, np.ndarray):
            raise _error(
                f"{where} is a {type(value).__name__}, not an np.ndarray.",
                "return numpy arrays, e.g. np.asarray(value, dtype=np.float64).",
            )
        if value.shape != actions.shape:
            raise _error(
                f"{where} has shape {value.shape}, expected {actions.shape} (= actions.shape).",
                "return one value per candidate and step: out[name][i, k] is the signal after "
                "step k + 1 of plan i; don't transpose, flatten or reduce the array.",
            )
        if not np.issubdtype(value.dtype, np.floating):
            raise _error(
                f"{where} has dtype {value.dtype}; expected a float dtype.",
                "convert it, e.g. value.astype(np.float64).",
            )
        finite = np.isfinite(value)
        if not finite.all():
            first = tuple(int(i) for i in np.argwhere(~finite)[0])
            raise _error(
                f"{where} is non-finite in {int((~finite).sum())} of its {value.size} entries "
                f"(the first at index {first} is {value[first]}).",
                "return finite floats: cap unbounded quantities (a large finite distance when "
                "nothing is in range) and guard divisions.",
            )
    return {name: out[name] for name in names}


_Frame = tuple[str, dict[str, Any]]


def _frame(where: str, names: tuple[str, ...], info: Any, **fields: Any) -> _Frame:
    """Record what a reset or step returned (copied: envs may reuse their buffers)."""
    signals = _check_info_signals(info, names, where)
    return where, {**copy.deepcopy(fields), "info['signals']": signals}


def _rollout(
    env: gym.Env[Any, Any],
    plan: npt.NDArray[np.int64],
    seed: int,
    names: tuple[str, ...],
    before_step: Callable[[str], object] | None = None,
) -> list[_Frame]:
    """Run ``plan`` from ``reset(seed=seed)``, resetting with ``seed + 1 + t`` if step t ends it.

    :param before_step: called with the upcoming step's label before every step.
    """
    observation, info = env.reset(seed=seed)
    frames = [_frame(f"reset(seed={seed})", names, info, observation=observation)]
    for t, action in enumerate(plan.tolist()):
        where = f"step {t} (action {action})"
        if before_step is not None:
            before_step(where)
        observation, reward, terminated, truncated, info = env.step(action)
        frames.append(
            _frame(
                where,
                names,
                info,
                observation=observation,
                reward=reward,
                terminated=terminated,
                truncated=truncated,
            )
        )
        if terminated or truncated:
            reset_seed = seed + 1 + t
            observation, info = env.reset(seed=reset_seed)
            where = f"reset(seed={reset_seed}) after the episode ended at step {t}"
            frames.append(_frame(where, names, info, observation=observation))
    return frames


def _first_difference(reference: list[_Frame], other: list[_Frame]) -> str | None:
    """Describe the first field that differs between two rollouts of the same plan."""
    for (where, fields), (_, other_fields) in zip(reference, other, strict=False):
        for key, value in fields.items():
            if not _same(value, other_fields[key]):
                other_value = other_fields[key]
                return f"at {where}, {key} is {value!r} in one run and {other_value!r} in the other"
    return None


def check_signal_predictor(
    env: gym.Env[Any, Any], *, seed: int = 0, horizon: int = 5, num_steps: int = 10
) -> None:
    """Check that ``env`` implements the :class:`SignalPredictor` contract; raise if not.

    Run it in your env's tests, like gymnasium's ``check_env``. It checks, in this order:

    1. a layer of ``env`` implements the protocol (:func:`find_signal_predictor`), with
       ``signal_names`` a non-empty tuple of distinct str, ``safe_action`` an int and
       ``predict_signals`` callable;
    2. ``env.action_space`` is ``Discrete`` and contains ``safe_action``;
    3. ``info["signals"]`` holds every name as a finite float after ``reset`` and every step;
    4. ``predict_signals`` accepts ``(1, 1)`` (``safe_action``), ``(n, horizon)`` (each action
       held) and a batch of random sequences, and returns exactly ``signal_names``, each an
       ``np.ndarray`` of the input's shape, float dtype, finite; without writing into
       ``actions`` or advancing ``env.unwrapped.np_random``;
    5. the env is deterministic: two runs of the same ``num_steps`` random actions from
       ``reset(seed=seed)`` match;
    6. ``predict_signals`` has no side effects: a third run calling it before every step
       matches too (observations, rewards, terminated, truncated and ``info["signals"]``,
       bitwise), and its outputs pass check 4 in every state visited;
    7. ``predict_signals`` is deterministic (the same input twice gives bitwise the same
       output) and its rows are independent (each row of a batch matches that row predicted
       alone, up to rounding).

    When an episode ends at step ``t``, both runs reset with ``seed + 1 + t`` and go on. Random
    actions come from a copy of ``env.action_space`` seeded with ``seed``. The env is left
    wherever the last run ended; ``env`` may be wrapped.

    :param env: the env to check, wrapped or not; it must be deterministic under
        ``reset(seed=...)``.
    :param seed: seeds the resets and the random actions.
    :param horizon: K, the length of the predicted action sequences.
    :param num_steps: the number of steps of each run.
    :raises SignalPredictorError: with what is wrong and how to fix it.
    :raises ValueError: ``horizon`` or ``num_steps`` is below 1.
    """
    if horizon < 1 or num_steps < 1:
        raise ValueError(
            f"check_signal_predictor: horizon and num_steps must be >= 1, "
            f"got horizon={horizon}, num_steps={num_steps}"
        )
    try:
        predictor = find_signal_predictor(env)
    except TypeError as exc:
        raise SignalPredictorError(str(exc)) from exc
    names = _check_members(predictor)
    space = _check_action_space(env, predictor.safe_action)

    sampler = copy.deepcopy(space)
    sampler.seed(seed)

    def sample(*shape: int) -> npt.NDArray[np.int64]:
        draws = [sampler.sample() for _ in range(math.prod(shape))]
        return np.array(draws, dtype=np.int64).reshape(shape)

    held = np.repeat(space.start + np.arange(space.n, dtype=np.int64)[:, None], horizon, axis=1)
    random_batch = sample(_RANDOM_BATCH, horizon)
    random_label = f"{_RANDOM_BATCH} random sequences, shape {random_batch.shape}"
    probes = {
        "safe_action for one step, shape (1, 1)": np.array([[predictor.safe_action]], np.int64),
        f"each action held for {horizon} steps, shape {held.shape}": held,
        random_label: random_batch,
    }
    plan = sample(num_steps)
    rng_owner = env.unwrapped

    _, info = env.reset(seed=seed)
    _check_info_signals(info, names, f"reset(seed={seed})")
    for label, actions in probes.items():
        _predict(predictor, actions, names, label, rng_owner)

    reference = _rollout(env, plan, seed, names)
    difference = _first_difference(reference, _rollout(env, plan, seed, names))
    if difference is not None:
        raise _error(
            f"the env is not deterministic under reset(seed=...): two runs of the same "
            f"{num_steps} actions from reset(seed={seed}) differ: {difference}.",
            "seed all randomness in reset() with super().reset(seed=seed) and draw only from "
            "self.np_random; the checker needs this to tell the env's randomness from side "
            "effects of predict_signals.",
        )
    probe = np.concatenate([held, random_batch])
    probe_label = f"each action held and {_RANDOM_BATCH} random sequences, shape {probe.shape}"
    probed = _rollout(
        env,
        plan,
        seed,
        names,
        before_step=lambda where: _predict(
            predictor, probe, names, f"{probe_label}, before {where}", rng_owner
        ),
    )
    difference = _first_difference(reference, probed)
    if difference is not None:
        raise _error(
            "calling predict_signals before every step changed the env's trajectory (same "
            f"{num_steps} actions from reset(seed={seed}), without vs with predicting): "
            f"{difference}.",
            "predict_signals must not change the env's state: compute on local copies (no "
            "assignments to self.*, no in-place updates of the env's arrays, no simulator "
            "stepping) and never draw from self.np_random.",
        )

    env.reset(seed=seed)
    first = _predict(predictor, random_batch, names, random_label, rng_owner)
    second = _predict(predictor, random_batch, names, random_label, rng_owner)
    for name in names:
        if not np.array_equal(first[name], second[name]):
            raise _error(
                f"predict_signals is not deterministic: two calls with the same actions "
                f"({random_label}) in the same state returned different {name!r}.",
                "make the prediction a pure function of the env's current state and `actions`: "
                "no random noise, no clocks, no state carried between calls.",
            )
    for i in range(len(random_batch)):
        alone = _predict(
            predictor, random_batch[i : i + 1], names, f"row {i} of {random_label}", rng_owner
        )
        for name in names:
            if not np.allclose(first[name][i], alone[name][0], rtol=_ROW_RTOL, atol=_ROW_ATOL):
                raise _error(
                    f"predict_signals rows are not independent: row {i} of a batch of "
                    f"{random_label} gives {name!r} = {first[name][i]}, but that row alone "
                    f"gives {alone[name][0]}.",
                    "compute row i only from the env's state and actions[i]: no statistics over "
                    "the batch (mean, max, normalisation) and no use of another row "
                    "(e.g. actions[0]).",
                )
