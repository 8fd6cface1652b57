"""``evoplan eval --backend ray``: the episodes of a run as Ray tasks, on one machine or a cluster.

:func:`~evoplan_gym.eval.runner.run_eval` hands its episode list to :class:`RayEpisodes`
instead of a process pool; everything else (the episode choice, the records, their order, the
resume) is the runner's, so a Ray run writes the same file as a local one, ``wall_s`` aside.
Each episode is one task asking for one CPU; a Ray worker process builds the condition's env and
policy on its first task and keeps them for the next ones of the same condition (every episode
starts from ``reset(seed=...)`` and a fresh policy state, so which worker runs it does not
matter, and Ray's retry of a task whose worker died gives the same record). Results are written
in episode order as they arrive; a killed run loses at most the finished episodes not yet
written, which the rerun runs again.

Without an address the runner starts a local Ray with ``workers`` CPUs (all cores when unset) and
stops it at the end; with one (``"auto"``, ``"ray://head:10001"``, ``"10.0.0.5:6379"``) it joins
that cluster, whose nodes need the same evoplan-gym installed. A Ray already started in the
process (``ray.init`` by the caller) is used as it is. Ray is the ``ray`` extra.
"""

from __future__ import annotations

import hashlib
import pickle
from collections.abc import Iterator, Sequence
from typing import Any

from evoplan_gym.eval.episodes import EpisodeRef
from evoplan_gym.eval.policy import resolve_policy
from evoplan_gym.extras import require

__all__ = ["RayEpisodes"]

# The worker process's env and policy: condition key -> (env, policy, prior).
_BUILT: dict[str, tuple[Any, Any, bool]] = {}


def _episode(key: str, condition: Any, ref: EpisodeRef, seed: int) -> dict[str, Any]:
    """One episode in a Ray worker (the body of the remote task)."""
    from evoplan_gym.eval.runner import _run_episode

    if key not in _BUILT:
        for env, _, _ in _BUILT.values():  # another condition's: one env per worker at a time
            env.close()
        _BUILT.clear()
        env = condition.make_env()
        policy, _ = resolve_policy(condition.policy, env)
        _BUILT[key] = (env, policy, condition.shield is not None and bool(condition.shield.alpha))
    env, policy, prior = _BUILT[key]
    return _run_episode(env, policy, ref, seed, prior)


class RayEpisodes:
    """Episodes as Ray tasks, their results in submission order (as ``Pool.imap`` gives them).

    :param condition: the :class:`~evoplan_gym.eval.runner.Condition` to run.
    :param address: the cluster to join; ``None``: a local Ray (or the one already started).
    :param workers: at most this many episodes at once (also the local Ray's CPUs); ``None``:
        as many as the Ray has CPUs.
    """

    def __init__(self, condition: Any, *, address: str | None, workers: int | None) -> None:
        ray = require("ray", "ray", "evoplan eval --backend ray")
        self._ray = ray
        self._started = False
        if not ray.is_initialized():
            kwargs: dict[str, Any] = {"address": address, "include_dashboard": False}
            if address is None:
                kwargs["num_cpus"] = workers
            ray.init(**kwargs, log_to_driver=False, configure_logging=False)
            self._started = True
        elif address is not None:
            raise ValueError(
                "--ray-address: this process already runs Ray (ray.init was called); "
                "drop the address to use that Ray"
            )
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.slots = max(1, min(workers or cpus, cpus))
        self._condition = ray.put(condition)
        self._key = hashlib.sha256(pickle.dumps(condition)).hexdigest()
        self._task = ray.remote(num_cpus=1)(_episode)
        self._pending: list[Any] = []

    def imap(self, tasks: Sequence[tuple[EpisodeRef, int]]) -> Iterator[dict[str, Any]]:
        """The results of ``tasks`` (episode, seed) in their order; ``slots`` run at once."""
        ray = self._ray
        queue = iter(tasks)
        submitted: list[Any] = []  # object refs in task order
        done: set[Any] = set()
        head = 0
        while head < len(tasks):
            while len(self._pending) < self.slots and len(submitted) < len(tasks):
                ref, seed = next(queue)
                future = self._task.remote(self._key, self._condition, ref, seed)
                submitted.append(future)
                self._pending.append(future)
            if submitted[head] not in done:
                # a timeout, so that a Ctrl-C reaches the runner's handler while we wait
                ready, _ = ray.wait(self._pending, num_returns=1, timeout=0.5)
                for future in ready:
                    self._pending.remove(future)
                    done.add(future)
                continue
            future = submitted[head]
            submitted[head] = None  # let the object store free it once read
            done.discard(future)
            head += 1
            yield ray.get(future)

    def terminate(self) -> None:
        """Cancel the episodes still running and stop the Ray this run started."""
        for future in self._pending:
            self._ray.cancel(future, force=True)
        self._pending.clear()
        if self._started:
            self._ray.shutdown()

    def join(self) -> None:
        """Nothing to wait for after :meth:`terminate` (``Pool``'s interface)."""
