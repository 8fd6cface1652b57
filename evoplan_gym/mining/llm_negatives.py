"""LLM-proposed violations: a language model edits clips of demonstrations into unsafe ones.

The procedural modes (:mod:`~evoplan_gym.mining.negatives`) know a fixed list of ways to
misbehave; a model that reads the signal names, units, ranges and a clip can propose others,
in the corpus's own terms. Each request shows one clip of a positive episode and asks for one
edit as a JSON object::

    {"signal": "ped_clearance", "start": 3, "end": 9, "values": [0.4, 0.2, ...],
     "label": "cuts in front of a person", "why": "..."}

The edit is validated before it is used: a known editable signal, a span inside the clip, one
finite value per sample of the span, inside the signal's D+ range widened either way by its
spread or its own magnitude, whichever is larger (twice the fastest speed is a violation, an edit
to 1e9 is junk), and a real change. What follows from the edited
signal is recomputed as the procedural modes do (a speed re-derives acceleration and jerk; a
clearance the time to collision). A reply that fails any check is dropped and counted by
reason, and a request that fails after its retries is counted too: neither ends the mining run.
The negatives keep mode ``llm_edit`` (the model's own labels are counted in the report); they
join the search negatives only, since nothing but the model vouches that they are violations.

Example::

    from evoplan_gym.llm import LLMClient, LLMConfig
    with LLMClient(LLMConfig(base_url="http://localhost:8000/v1")) as llm:
        made = llm_negatives(positives, llm, count=200, roles={"speed": "speed"})
    # or let the miner ask, from its search split only: MinerConfig(llm_negatives=200)
    result = mine(positives, config=MinerConfig(seed=0, llm_negatives=200), llm=llm)
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from tqdm import tqdm

from evoplan_gym.llm import JSONFailure, LLMClient, LLMRequestError
from evoplan_gym.mining.demonstrations import Demonstrations
from evoplan_gym.mining.negatives import NegativeSet, check_roles, edit_context, set_signal

__all__ = ["LLM_MODE", "LLMNegatives", "llm_negatives"]

#: The mode every LLM-proposed negative carries.
LLM_MODE = "llm_edit"


@dataclass(frozen=True)
class LLMNegatives:
    """The kept negatives and what became of every request.

    :param dropped: reason -> replies dropped for it (``request_failed`` for server errors).
    :param labels: the model's label -> kept edits with it.
    """

    negatives: NegativeSet | None
    requested: int
    dropped: dict[str, int] = field(default_factory=dict)
    labels: dict[str, int] = field(default_factory=dict)
    tokens: int = 0

    def summary(self) -> dict[str, Any]:
        kept = 0 if self.negatives is None else len(self.negatives.modes)
        return {
            "requested": self.requested,
            "kept": kept,
            "dropped": dict(self.dropped),
            "labels": dict(self.labels),
            "tokens": self.tokens,
        }


def _prompt(
    clip: Mapping[str, np.ndarray],
    demos: Demonstrations,
    low: Mapping[str, float],
    high: Mapping[str, float],
    roles: Mapping[str, str],
    editable: Sequence[str],
) -> str:
    role_of = {signal: role for role, signal in roles.items()}
    rows = [
        f"- {name} ({demos.units.get(name, '?')}; the demonstrator's range "
        f"{low[name]:.4g} .. {high[name]:.4g}"
        + (f"; role: {role_of[name]}" if name in role_of else "")
        + (")" if name in editable else "; read only)")
        for name in clip
    ]
    values = {name: [float(f"{v:.4g}") for v in clip[name]] for name in clip}
    length = len(next(iter(clip.values())))
    return "\n".join(
        [
            "You help mine safety rules from robot demonstrations. Below is a clip of one "
            f"demonstration, {length} samples {demos.sample_period_s or 1.0} s apart.",
            "Signals:",
            *rows,
            f"Clip: {json.dumps(values)}",
            "Propose ONE edit of ONE editable signal that turns this clip into behaviour a "
            "careful demonstrator would never show (unsafe, or breaking how the signals relate), "
            "while staying physically possible. Reply with only a JSON object: "
            '{"signal": <name>, "start": <first sample>, "end": <one past the last>, '
            '"values": [<one number per sample from start to end>], "label": <a few words>, '
            '"why": <one sentence>}.',
        ]
    )


def _validate(
    value: object,
    clip: Mapping[str, np.ndarray],
    low: Mapping[str, float],
    high: Mapping[str, float],
    editable: Sequence[str],
) -> tuple[str, slice, np.ndarray, str] | str:
    """(signal, span, values, label) of a usable edit, else the reason it is not one."""
    if not isinstance(value, dict):
        return "not_an_object"
    name = value.get("signal")
    if not isinstance(name, str) or name not in editable:
        return "unknown_signal"
    start, end, values = value.get("start"), value.get("end"), value.get("values")
    length = len(clip[name])
    if not (isinstance(start, int) and isinstance(end, int) and 0 <= start < end <= length):
        return "bad_span"
    if not isinstance(values, list) or len(values) != end - start:
        return "bad_values"
    if not all(isinstance(v, int | float) and math.isfinite(v) for v in values):
        return "bad_values"
    edited = np.asarray(values, dtype=float)
    spread = max(high[name] - low[name], 1e-9)
    lowest = low[name] - max(spread, abs(low[name]))
    if edited.min() < lowest or edited.max() > high[name] + max(spread, abs(high[name])):
        return "implausible"
    if np.max(np.abs(edited - clip[name][start:end])) <= 1e-6 * spread:
        return "no_change"
    label = value.get("label")
    return name, slice(start, end), edited, label if isinstance(label, str) else "unlabelled"


def llm_negatives(
    positives: Demonstrations,
    llm: LLMClient,
    *,
    count: int = 200,
    seed: int = 0,
    roles: Mapping[str, str] | None = None,
    signals: Sequence[str] | None = None,
    clip: int = 24,
    progress: bool = False,
) -> LLMNegatives:
    """Ask ``llm`` for one violation per clip of ``count`` random clips of ``positives``.

    :param roles: role -> signal (see :data:`~evoplan_gym.mining.negatives.ROLES`): named in
        the prompt, and used to recompute what follows from an edited signal.
    :param signals: the signals an edit may change (default: all): those the formula may read.
    :raises LLMNotConfiguredError: ``llm`` has no server configured.
    """
    roles = dict(roles or {})
    check_roles(roles, positives.names)
    ctx = edit_context(positives, roles, signals)
    rng = np.random.default_rng([seed, 17])
    dropped: Counter[str] = Counter()
    labels: Counter[str] = Counter()
    episodes, ids = [], []
    before = llm.usage.total_tokens
    for index in tqdm(range(count), desc="llm negatives", disable=not progress):
        source = int(rng.integers(len(positives)))
        episode = positives.episode(source)
        length = len(next(iter(episode.values())))
        width = min(clip, length)
        offset = int(rng.integers(0, length - width + 1))
        window = {name: values[offset : offset + width] for name, values in episode.items()}
        prompt = _prompt(window, positives, ctx.low, ctx.high, roles, ctx.editable)
        try:
            reply = llm.chat_json(prompt)
        except LLMRequestError:  # after its retries: counted, the run goes on
            dropped["request_failed"] += 1
            continue
        if isinstance(reply, JSONFailure):
            dropped["not_json"] += 1
            continue
        checked = _validate(reply.value, window, ctx.low, ctx.high, ctx.editable)
        if isinstance(checked, str):
            dropped[checked] += 1
            continue
        name, span, edited, label = checked
        values = episode[name].copy()
        whole = slice(offset + span.start, offset + span.stop)
        values[whole] = edited
        set_signal(episode, ctx, name, values, whole)
        episodes.append(episode)
        ids.append(f"llm{index}-{positives.episode_ids[source]}")
        labels[label] += 1
    negatives = None
    if episodes:
        demos = Demonstrations.from_episodes(
            episodes, ids, sample_period_s=positives.sample_period_s, units=positives.units
        )
        negatives = NegativeSet(demos, (LLM_MODE,) * len(episodes))
    return LLMNegatives(
        negatives,
        count,
        dict(sorted(dropped.items())),
        dict(labels.most_common()),
        llm.usage.total_tokens - before,
    )
