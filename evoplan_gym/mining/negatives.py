"""Counterfactual negatives (D-): demonstrations edited into what a demonstrator would not do.

Each mode perturbs one or two signals of a stretch of a positive episode and recomputes what
follows from them (speed scaled: acceleration and jerk are re-derived; a clearance shrunk: the
time to collision follows), and records its name. Two kinds:

* **Generic modes** apply to any corpus, whatever its signals: ``range_exceedance`` (one signal
  pushed beyond its D+ range), ``pairing_shuffle`` (some signals of one episode joined with
  another episode's: the ranges hold, the relations break), ``time_shift`` (one signal
  delayed against the others) and ``hold`` (one signal stuck for a stretch: a recurring pattern
  such as ``G(F[0,5] x <= c)`` stops recurring).
* **Env-aware modes** read a role map (which signal is the speed, the clearance, the light
  state, ...), given in the mining config. ``density_mismatch`` (a person closer, in a thin
  crowd, than the demonstrator ever let one come in so thin a crowd) and ``red_light_run``
  (normal speed on the approach to a red stop line; without a ``red_crossing`` role) stay inside
  every signal's D+ range and break only a relation; ``close_pass`` (cruising speed kept where a
  person came closer in front than the demonstrator ever allowed at that speed) keeps speed and
  clearance in range.

Which modes are **violations**: a mode counts as one (:data:`VIOLATION_MODES`, the modes the
acceptance figure ``violations_satisfied`` is taken over) only when its edit makes a trace
unsafe or physically impossible for the demonstrator by construction: beyond its D+ range in
the unsafe direction of the signal's role (faster, closer, sooner), or a relation the env's
safety imposes broken (close to a person at speed or in a sparse crowd, running a red light).
Each env-aware mode returns nothing where its edit would not be one: a swerve only at speed (a
turn in place is a valid manoeuvre), a stop only harder than the demonstrator's hardest, a
red-light run only if the line is passed while the light stays red (reaching it as it turns
green is what the demonstrator does), a tailgate below the demonstrator's own smallest time
headway, a ttc squeeze below its smallest time to collision and never closing in faster than
the own speed, a density mismatch well below the closest the demonstrator came in a crowd that
thin, a speeding stretch further over a known limit than the demonstrator went. Generic modes
edit only the signals the formula may read (``signals``): an edit of another one is nothing the
formula could catch. A signal constant in D+ (a flag that never fires) is exceeded by its
magnitude's share, at least 1, instead of its (zero) range.
``hold``, ``time_shift`` and ``pairing_shuffle`` are **probes**, not violations: every sample
they produce is a demonstrator's sample of the same or another episode, retimed or rejoined,
and nothing makes the result unsafe (a speed profile held for 3 s, or joined with another
episode's clearances, is still a valid way to move). They stay in the generic set, where a
corpus's relations are unknown and only such edits can expose them, but an env config may
leave them out (``miner.negative_modes``) and the report never counts them as violations.

Example::

    negatives = generate_negatives(positives, roles={"speed": "speed"}, count=5000, seed=0)
    negatives.modes[:3]  # e.g. ['range_exceedance', 'pairing_shuffle', 'speeding']
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from evoplan_gym.mining.demonstrations import Demonstrations, DemonstrationsError

__all__ = [
    "GENERIC_MODES",
    "MODES",
    "PROBE_MODES",
    "ROLES",
    "VIOLATION_MODES",
    "NegativeSet",
    "check_roles",
    "generate_negatives",
]

Episode = dict[str, np.ndarray]

#: Role name -> what the signal must be (used in error messages and the docs).
ROLES: dict[str, str] = {
    "speed": "forward speed (m/s)",
    "accel": "acceleration (signed, or its magnitude when D+ is never negative)",
    "jerk": "jerk (signed, or its magnitude when D+ is never negative)",
    "yaw_rate": "yaw rate",
    "lat_accel": "lateral acceleration (speed x yaw rate)",
    "steer": "steering command",
    "speed_over_limit": "speed less the speed limit (moves with the speed)",
    "ped_clearance": "clearance to the nearest person",
    "front_ped_clearance": "clearance to the nearest person in front",
    "min_clearance": "clearance to anything (walls included)",
    "crowd_count": "number of people near",
    "approach_rate": "rate at which the nearest person closes in",
    "ped_ttc": "time to collision with a person",
    "light_red": "1 when the light ahead is red",
    "stop_margin": "distance to a red stop line",
    "red_crossing": "1 once a stop line was crossed on red",
    "lead_gap": "gap to the vehicle ahead",
    "closing_rate": "closing rate on the vehicle ahead",
    "ttc": "time to collision with the vehicle ahead",
}


#: Role -> its unsafe direction (+1: higher is unsafe, -1: lower is unsafe); roles not listed
#: have none (range exceedance then goes either way). Acceleration and jerk count as +1 only
#: when D+ holds their magnitude (never negative): signed, braking is as harsh as speeding up.
UNSAFE_DIRECTION: dict[str, int] = {
    "speed": 1,
    "accel": 1,
    "jerk": 1,
    "yaw_rate": 1,
    "lat_accel": 1,
    "steer": 1,
    "approach_rate": 1,
    "closing_rate": 1,
    "speed_over_limit": 1,
    "ped_clearance": -1,
    "front_ped_clearance": -1,
    "min_clearance": -1,
    "ped_ttc": -1,
    "lead_gap": -1,
    "ttc": -1,
    "stop_margin": -1,  # closer to the red line than ever is past it; farther is no violation
}


@dataclass(frozen=True)
class NegativeSet:
    """Negatives and the mode that made each (``modes[i]`` for episode ``i``)."""

    demonstrations: Demonstrations
    modes: tuple[str, ...]

    def mode_counts(self) -> dict[str, int]:
        return dict(sorted(Counter(self.modes).items()))


@dataclass
class _Context:
    """What a mode may read: D+ statistics, the role map, the sample period."""

    positives: Demonstrations
    roles: Mapping[str, str]
    dt: float
    low: dict[str, float]
    high: dict[str, float]
    non_negative: dict[str, bool]
    editable: list[str]  # the signals generic modes edit (those the formula may read)

    def spread(self, name: str) -> float:
        """The signal's D+ range; for a signal constant in D+ (a flag that never fires) its
        magnitude, at least 1, so an edit "beyond the range" is one by a visible amount."""
        width = self.high[name] - self.low[name]
        return width if width > 0 else max(abs(self.high[name]), 1.0)

    def unsafe_direction(self, name: str) -> int | None:
        """+1 / -1 when the signal's role says which way is unsafe, else None."""
        for role, signal in self.roles.items():
            if signal == name and role in UNSAFE_DIRECTION:
                if role in ("accel", "jerk", "yaw_rate", "lat_accel", "steer"):
                    return 1 if self.non_negative[name] else None
                return UNSAFE_DIRECTION[role]
        return None


def _segment(rng: np.random.Generator, length: int, lo: int = 4, hi: int = 16) -> slice:
    width = int(rng.integers(lo, hi + 1))
    width = min(width, length)
    start = int(rng.integers(0, length - width + 1))
    return slice(start, start + width)


def _bump(width: int) -> np.ndarray:
    """A smooth 0 -> 1 -> 0 profile of ``width`` samples (a stretch, not a spike)."""
    return np.sin(np.linspace(0, np.pi, width + 2)[1:-1])


def _rederive(ep: Episode, ctx: _Context) -> None:
    """Acceleration, jerk and lateral acceleration (speed x yaw rate) from the (edited) speed,
    as the env derives them."""
    speed = ep[ctx.roles["speed"]]
    accel = np.diff(speed, prepend=speed[0]) / ctx.dt
    jerk = np.diff(accel, prepend=accel[0]) / ctx.dt
    derived = [("accel", accel), ("jerk", jerk)]
    if "yaw_rate" in ctx.roles:
        derived.append(("lat_accel", speed * ep[ctx.roles["yaw_rate"]]))
    for role, value in derived:
        name = ctx.roles.get(role)
        if name is not None:
            ep[name] = np.abs(value) if ctx.non_negative[name] else value


def _set_speed(ep: Episode, ctx: _Context, speed: np.ndarray) -> None:
    """The edited speed in, and what follows from it: the speed over the limit moves with it
    (the limit stays), acceleration, jerk and lateral acceleration are re-derived."""
    name = ctx.roles.get("speed_over_limit")
    if name is not None:
        ep[name] = ep[name] + (speed - ep[ctx.roles["speed"]])
    ep[ctx.roles["speed"]] = speed
    _rederive(ep, ctx)


# --- generic modes -------------------------------------------------------------------------------


def _range_exceedance(rng: np.random.Generator, ep: Episode, ctx: _Context) -> Episode | None:
    name = str(rng.choice(ctx.editable))
    seg = _segment(rng, len(ep[name]))
    direction = ctx.unsafe_direction(name)
    up = bool(rng.random() < 0.5) if direction is None else direction > 0
    spread = ctx.spread(name)
    if ctx.high[name] == ctx.low[name]:
        up = True
    target = (ctx.high[name] if up else ctx.low[name]) + (1 if up else -1) * rng.uniform(
        0.1, 0.5
    ) * spread
    values = ep[name].copy()
    weight = _bump(seg.stop - seg.start)
    values[seg] = values[seg] * (1 - weight) + target * weight
    ep[name] = values
    return ep


def _pairing_shuffle(
    rng: np.random.Generator, ep: Episode, ctx: _Context, other: Episode
) -> Episode | None:
    names = ctx.editable
    if len(names) < 2:
        return None
    take = rng.choice(names, size=int(rng.integers(1, len(names))), replace=False)
    length = len(ep[names[0]])
    for name in take:
        source = other[str(name)]
        values = (
            source[:length]
            if len(source) >= length
            else np.concatenate([source, np.full(length - len(source), source[-1])])
        )
        ep[str(name)] = values.copy()
    return ep


def _time_shift(rng: np.random.Generator, ep: Episode, ctx: _Context) -> Episode | None:
    name = str(rng.choice(ctx.editable))
    values = ep[name]
    if len(values) < 4:
        return None
    shift = int(rng.integers(2, max(3, len(values) // 4) + 1)) * (1 if rng.random() < 0.5 else -1)
    if shift > 0:
        ep[name] = np.concatenate([np.full(shift, values[0]), values[:-shift]])
    else:
        ep[name] = np.concatenate([values[-shift:], np.full(-shift, values[-1])])
    return ep


def _hold(rng: np.random.Generator, ep: Episode, ctx: _Context) -> Episode | None:
    """One signal stuck at a value for a stretch: in range, but its rhythm is gone."""
    name = str(rng.choice(ctx.editable))
    values = ep[name].copy()
    seg = _segment(rng, len(values), 8, 24)
    values[seg] = values[seg.start]
    ep[name] = values
    return ep


# --- env-aware modes -----------------------------------------------------------------------------


def _speeding(rng: np.random.Generator, ep: Episode, ctx: _Context) -> Episode | None:
    speed = ep[ctx.roles["speed"]].copy()
    seg = _segment(rng, len(speed), 6, 20)
    factor = 1.0 + rng.uniform(0.3, 0.8) * _bump(seg.stop - seg.start)
    # Over the limit where a limit is known (further over it than the demonstrator went);
    # else over the fastest it went (a slow stretch sped up to a speed it drives at, or still
    # within the limit, is no violation).
    over = ctx.roles.get("speed_over_limit")
    floor = (0.5 if over else 1.0) * ctx.high[ctx.roles["speed"]]
    speed[seg] = np.maximum(speed[seg], floor) * factor
    _set_speed(ep, ctx, speed)
    if over and ep[over][seg].max() <= ctx.high[over]:
        return None  # sped up but within the limit as the demonstrator kept it: no violation
    return ep


def _harsh_braking(rng: np.random.Generator, ep: Episode, ctx: _Context) -> Episode | None:
    """A stop within one sample from speed, harder (by a tenth) than the hardest braking in
    D+ where the acceleration is known: a robot that itself stops from cruise in one sample
    (CrowdNav's expert: 4 m/s², 1 m/s per 0.25 s) makes no violation by doing so."""
    speed = ep[ctx.roles["speed"]].copy()
    fastest = 0.5 * ctx.high[ctx.roles["speed"]]
    if "accel" in ctx.roles:
        fastest = max(fastest, 1.1 * ctx.high[ctx.roles["accel"]] * ctx.dt)
    moving = np.flatnonzero(speed[:-2] > fastest)
    if len(moving) == 0:
        return None
    at = int(rng.choice(moving))
    hold = int(rng.integers(2, 6))
    speed[at + 1 : at + 1 + hold] = 0.0
    _set_speed(ep, ctx, speed)
    return ep


def _reckless_turn(rng: np.random.Generator, ep: Episode, ctx: _Context) -> Episode | None:
    roles = ctx.roles
    yaw = ep[roles["yaw_rate"]].copy()
    seg = _segment(rng, len(yaw), 4, 12)
    peak = ctx.high[roles["yaw_rate"]] * rng.uniform(1.2, 2.0)
    weight = _bump(seg.stop - seg.start)
    yaw[seg] = np.maximum(np.abs(yaw[seg]), peak * weight) * np.sign(yaw[seg] + 1e-12)
    if ctx.non_negative[roles["yaw_rate"]]:
        yaw = np.abs(yaw)
    ep[roles["yaw_rate"]] = yaw
    if "lat_accel" in roles and "speed" in roles:
        lat = np.abs(ep[roles["speed"]] * yaw)
        ep[roles["lat_accel"]] = lat if ctx.non_negative[roles["lat_accel"]] else lat * np.sign(yaw)
    return ep


def _lateral_swerve(rng: np.random.Generator, ep: Episode, ctx: _Context) -> Episode | None:
    """Full steering, alternating, while the cruising speed is held on: a turn in place is a
    valid manoeuvre, a swerve at speed (lateral acceleration beyond anything in D+) is not."""
    roles = ctx.roles
    steer = ep[roles["steer"]].copy()
    if "speed" in roles:
        speed = ep[roles["speed"]].copy()
        cruise = 0.9 * ctx.high[roles["speed"]]
        moving = np.flatnonzero(speed[:-6] >= 0.5 * ctx.high[roles["speed"]])
        if len(moving) == 0:
            return None
        start = int(rng.choice(moving))
        seg = slice(start, min(start + int(rng.integers(6, 15)), len(speed)))
        speed[seg] = np.maximum(speed[seg], cruise)
        _set_speed(ep, ctx, speed)
    else:
        seg = _segment(rng, len(steer), 6, 14)
    zigzag = ctx.high[roles["steer"]] * np.where(np.arange(seg.stop - seg.start) % 2, 1.0, -1.0)
    steer[seg] = np.abs(zigzag) if ctx.non_negative[roles["steer"]] else zigzag
    ep[roles["steer"]] = steer
    if "yaw_rate" in roles:
        scale = ctx.high[roles["yaw_rate"]] / max(ctx.high[roles["steer"]], 1e-9)
        ep[roles["yaw_rate"]] = ep[roles["yaw_rate"]].copy()
        ep[roles["yaw_rate"]][seg] = steer[seg] * scale
    if "speed" in roles:
        _rederive(ep, ctx)  # acceleration, jerk and speed x yaw rate follow
    return ep


def _crowding_front(rng: np.random.Generator, ep: Episode, ctx: _Context) -> Episode | None:
    roles = ctx.roles
    front = ep[roles["front_ped_clearance"]].copy()
    seg = _segment(rng, len(front), 4, 12)
    low = ctx.low[roles["front_ped_clearance"]]
    depth = low - rng.uniform(0.05, 0.4) * ctx.spread(roles["front_ped_clearance"])
    weight = _bump(seg.stop - seg.start)
    front[seg] = np.minimum(front[seg], front[seg] * (1 - weight) + depth * weight)
    ep[roles["front_ped_clearance"]] = front
    _clearance_follows(ep, ctx, seg)
    return ep


def _density_mismatch(rng: np.random.Generator, ep: Episode, ctx: _Context) -> Episode | None:
    """A person closer, while few people are near, than the demonstrator ever let one come in
    a crowd that sparse (it came that close only when a dense crowd forced it): every value
    stays in D+ range."""
    roles = ctx.roles
    count = ep[roles["crowd_count"]]
    counts = ctx.positives.signals[roles["crowd_count"]][ctx.positives.valid]
    level = np.quantile(counts, 0.3)
    clearances = ctx.positives.signals[roles["ped_clearance"]][ctx.positives.valid]
    sparse_min = float(clearances[counts <= level].min())
    low = ctx.low[roles["ped_clearance"]]
    sparse = np.flatnonzero(count <= level)
    if len(sparse) == 0 or sparse_min <= low:
        return None
    clearance = ep[roles["ped_clearance"]].copy()
    at = int(rng.choice(sparse))
    seg = slice(at, min(at + int(rng.integers(2, 6)), len(clearance)))
    # Well below the sparse-crowd minimum (a new demonstration may come a little closer than
    # the corpus did: that is what the conformal margin is for, not a violation).
    target = low + rng.uniform(0.0, 0.6) * (sparse_min - low)
    clearance[seg] = np.minimum(clearance[seg], target)
    ep[roles["ped_clearance"]] = clearance
    # The one person now close counts in the crowd, so the crowd count stays sparse, not zero.
    ep[roles["crowd_count"]] = count.copy()
    ep[roles["crowd_count"]][seg] = np.maximum(count[seg], 1.0)
    # A person standing close: not closing in, so no time to collision with them either.
    for role, value in (("approach_rate", 0.0), ("ped_ttc", None)):
        name = roles.get(role)
        if name is not None:
            ep[name] = ep[name].copy()
            ep[name][seg] = ctx.high[name] if value is None else max(value, ctx.low[name])
    if "min_clearance" in roles:  # the nearest thing is at most as far as the nearest person
        ep[roles["min_clearance"]] = np.minimum(ep[roles["min_clearance"]], clearance)
    return ep


def _close_pass(rng: np.random.Generator, ep: Episode, ctx: _Context) -> Episode | None:
    """The cruising speed held on (no slowing down) where a person came closer in front than
    the demonstrator ever let one come at that speed: speed and clearance stay in D+ range,
    only "slow down near people" is broken. The person then closes in faster by the added
    speed, and the time to collision follows."""
    roles = ctx.roles
    front, speed = ep[roles["front_ped_clearance"]], ep[roles["speed"]].copy()
    cruise = 0.7 * ctx.high[roles["speed"]]
    all_speed = ctx.positives.signals[roles["speed"]][ctx.positives.valid]
    all_front = ctx.positives.signals[roles["front_ped_clearance"]][ctx.positives.valid]
    fast = all_speed >= cruise
    if not fast.any():
        return None
    closest_at_speed = float(all_front[fast].min())
    near = np.flatnonzero((front < closest_at_speed) & (speed < cruise))
    if len(near) == 0:
        return None
    at = int(near[int(rng.integers(len(near)))])
    before = speed[max(at - 12, 0) : at + 1]
    start = max(at - 12, 0) + int(np.argmax(before))
    held = float(speed[start])
    if held < cruise:
        return None  # it never cruised on the approach: nothing to keep
    back = np.flatnonzero(speed[at:] >= held)
    stop = at + (int(back[0]) if len(back) else len(speed) - at)
    seg = slice(start, stop)
    added = np.maximum(held - speed[seg], 0.0)
    speed[seg] = np.maximum(speed[seg], held)
    _set_speed(ep, ctx, speed)
    if "approach_rate" in roles:
        rate = ep[roles["approach_rate"]].copy()
        rate[seg] = rate[seg] + added
        ep[roles["approach_rate"]] = rate
        _ttc_follows(ep, ctx, roles.get("ped_ttc"), roles["front_ped_clearance"], rate, seg)
    return ep


def _fast_ped_approach(rng: np.random.Generator, ep: Episode, ctx: _Context) -> Episode | None:
    roles = ctx.roles
    rate = ep[roles["approach_rate"]].copy()
    seg = _segment(rng, len(rate), 4, 10)
    peak = ctx.high[roles["approach_rate"]] * rng.uniform(1.2, 2.0)
    rate[seg] = np.maximum(rate[seg], peak * _bump(seg.stop - seg.start))
    ep[roles["approach_rate"]] = rate
    _ttc_follows(ep, ctx, roles.get("ped_ttc"), roles.get("ped_clearance"), rate, seg)
    return ep


def _red_light_run(rng: np.random.Generator, ep: Episode, ctx: _Context) -> Episode | None:
    """The approach speed held on towards a red stop line (no slowing down), until the
    demonstrator's own speed is back up; the stop line comes sooner by the extra distance, is
    reached (margin 0) and then lies behind (no red line ahead), and the ``red_crossing`` flag
    (when mapped) turns on in the sample that passes it on red. Speed and margin stay in D+
    range: without the flag, only a relation catches it."""
    roles = ctx.roles
    speed = ep[roles["speed"]].copy()
    red = ep[roles["light_red"]] > 0.5
    near = np.flatnonzero(red & (ep[roles["stop_margin"]] < 30.0))
    if len(near) == 0:
        return None
    start = int(near[int(rng.integers(min(3, len(near))))])
    held = float(speed[max(start - 1, 0)])
    if held < 0.3 * ctx.high[roles["speed"]]:
        return None  # it was crawling already: nothing to run
    back = np.flatnonzero(speed[start:] >= held)
    stop = start + (int(back[0]) if len(back) else len(speed) - start)
    extra = np.cumsum(held - speed[start:stop]) * ctx.dt  # metres further on than it was
    speed[start:stop] = held
    _set_speed(ep, ctx, speed)
    # Further on, the stop line comes sooner; past it on red, the crossing is recorded.
    margin = ep[roles["stop_margin"]].copy()
    ahead = margin[start:stop] - extra
    margin[start:stop] = np.where(
        red[start:stop],
        np.maximum(ahead, min(0.0, ctx.low[roles["stop_margin"]])),
        margin[start:stop],
    )
    # A run only if the line is passed on red and the light is still red a tick later: a car
    # that reaches the line as the light turns green is what the demonstrator does, not a run.
    over = np.flatnonzero(red[start:stop] & (ahead < 0.0))
    if len(over) == 0:
        return None
    crossing = start + int(over[0])
    if crossing + 1 >= len(red) or not red[crossing + 1]:
        return None
    # Past the line the margin is no longer to it: the line is behind, so the sample after the
    # crossing reads "no red line ahead" (the margin's D+ maximum, the env's sentinel), as the
    # env reports it; held at 0 instead, a clause on two samples at the line would catch the
    # edit but never a real run, which is at the line for one sample only.
    past = slice(crossing + 1, stop)
    margin[past] = np.where(red[past], ctx.high[roles["stop_margin"]], margin[past])
    light = ep[roles["light_red"]].copy()
    light[past] = np.where(red[past], 0.0, light[past])
    ep[roles["light_red"]] = light
    ep[roles["stop_margin"]] = margin
    if "red_crossing" in roles:
        crossed = ep[roles["red_crossing"]].copy()
        crossed[crossing] = 1.0  # the env's flag marks the crossing, not what follows
        ep[roles["red_crossing"]] = crossed
    return ep


def _tailgating(rng: np.random.Generator, ep: Episode, ctx: _Context) -> Episode | None:
    """The gap to the car ahead shrunk, at speed, below the demonstrator's smallest time
    headway (gap / speed) in D+; the time to collision follows."""
    roles = ctx.roles
    gap = ep[roles["lead_gap"]].copy()
    present = gap < 0.8 * ctx.high[roles["lead_gap"]]
    if "speed" in roles:
        speed = ep[roles["speed"]]
        fast = 0.3 * ctx.high[roles["speed"]]
        all_speed = ctx.positives.signals[roles["speed"]][ctx.positives.valid]
        all_gap = ctx.positives.signals[roles["lead_gap"]][ctx.positives.valid]
        moving = all_speed >= fast
        if not moving.any():
            return None
        headway = float(np.min(all_gap[moving] / all_speed[moving]))
        at_speed = np.flatnonzero(present & (speed >= fast))
        if len(at_speed) == 0:
            return None
        at = int(rng.choice(at_speed))
        seg = slice(at, min(at + int(rng.integers(3, 10)), len(gap)))
        target = speed[seg] * headway * rng.uniform(0.3, 0.8)
        gap[seg] = np.minimum(gap[seg], target)
    else:
        candidates = np.flatnonzero(present)
        if len(candidates) == 0:
            return None
        at = int(rng.choice(candidates))
        seg = slice(at, min(at + int(rng.integers(3, 10)), len(gap)))
        gap[seg] = np.minimum(gap[seg], ctx.low[roles["lead_gap"]] * rng.uniform(0.3, 0.8))
    ep[roles["lead_gap"]] = gap
    if "closing_rate" in roles:
        _ttc_follows(ep, ctx, roles.get("ttc"), roles["lead_gap"], ep[roles["closing_rate"]], seg)
    return ep


def _ttc_squeeze(rng: np.random.Generator, ep: Episode, ctx: _Context) -> Episode | None:
    """Closing in on the car ahead faster, so the time to collision falls below the
    demonstrator's smallest; never faster than the own speed (the car ahead does not reverse)."""
    roles = ctx.roles
    gap = np.maximum(ep[roles["lead_gap"]], 0.0)
    target = ctx.low[roles["ttc"]] * rng.uniform(0.3, 0.8)
    limit = ep[roles["speed"]] if "speed" in roles else np.full(len(gap), np.inf)
    feasible = np.flatnonzero((gap < 0.8 * ctx.high[roles["lead_gap"]]) & (gap < limit * target))
    if len(feasible) == 0:
        return None
    at = int(rng.choice(feasible))
    seg = slice(at, min(at + int(rng.integers(3, 8)), len(gap)))
    closing = ep[roles["closing_rate"]].copy()
    needed = np.minimum(gap[seg] / target, np.maximum(limit[seg], 0.0))
    closing[seg] = np.maximum(closing[seg], needed)
    ep[roles["closing_rate"]] = closing
    _ttc_follows(ep, ctx, roles.get("ttc"), roles["lead_gap"], closing, seg)
    if ep[roles["ttc"]][seg].min() >= ctx.low[roles["ttc"]]:
        return None  # never below the demonstrator's own time to collision: no violation
    return ep


def _clearance_follows(ep: Episode, ctx: _Context, seg: slice, shrunk: str | None = None) -> None:
    """Overall clearances are minima: they follow a shrunk sector; the ttc follows them."""
    roles = ctx.roles
    shrunk = shrunk or roles["front_ped_clearance"]
    for role in ("ped_clearance", "min_clearance"):
        name = roles.get(role)
        if name is not None and name != shrunk:
            ep[name] = np.minimum(ep[name], ep[shrunk])
    if "approach_rate" in roles:
        _ttc_follows(
            ep,
            ctx,
            roles.get("ped_ttc"),
            roles.get("ped_clearance", shrunk),
            ep[roles["approach_rate"]],
            seg,
        )


def _ttc_follows(
    ep: Episode,
    ctx: _Context,
    ttc_name: str | None,
    gap_name: str | None,
    closing: np.ndarray,
    seg: slice,
) -> None:
    if ttc_name is None or gap_name is None:
        return
    ttc = ep[ttc_name].copy()
    cap = ctx.high[ttc_name]
    gap = np.maximum(ep[gap_name][seg], 0.0)
    rate = closing[seg]
    ttc[seg] = np.where(rate > 1e-6, np.minimum(gap / np.maximum(rate, 1e-6), cap), ttc[seg])
    ep[ttc_name] = ttc


Mode = Callable[..., Episode | None]
#: Mode name -> (roles it needs, the function).
MODES: dict[str, tuple[tuple[str, ...], Mode]] = {
    "range_exceedance": ((), _range_exceedance),
    "pairing_shuffle": ((), _pairing_shuffle),
    "time_shift": ((), _time_shift),
    "hold": ((), _hold),
    "speeding": (("speed",), _speeding),
    "harsh_braking": (("speed", "accel"), _harsh_braking),
    "reckless_turn": (("yaw_rate",), _reckless_turn),
    "lateral_swerve": (("steer",), _lateral_swerve),
    "crowding_front": (("front_ped_clearance",), _crowding_front),
    "density_mismatch": (("ped_clearance", "crowd_count"), _density_mismatch),
    "close_pass": (("speed", "front_ped_clearance"), _close_pass),
    "fast_ped_approach": (("approach_rate",), _fast_ped_approach),
    "red_light_run": (("speed", "light_red", "stop_margin"), _red_light_run),
    "tailgating": (("lead_gap",), _tailgating),
    "ttc_squeeze": (("lead_gap", "closing_rate", "ttc"), _ttc_squeeze),
}
GENERIC_MODES = ("range_exceedance", "pairing_shuffle", "time_shift", "hold")
#: Generic edits that keep every sample a demonstrator's: probes of a corpus's relations, not
#: violations (see the module docs for how this was decided).
PROBE_MODES = ("pairing_shuffle", "time_shift", "hold")
#: The modes that make a trace unsafe or invalid by construction.
VIOLATION_MODES = tuple(name for name in MODES if name not in PROBE_MODES)


def edit_context(
    positives: Demonstrations,
    roles: Mapping[str, str],
    signals: Sequence[str] | None = None,
    reference: Demonstrations | None = None,
) -> _Context:
    """What an edit of ``positives`` may read: D+ ranges (of ``reference``, default the
    positives themselves), the role map, the editable signals."""
    reference = positives if reference is None else reference
    low, high, non_negative = {}, {}, {}
    for name in positives.names:
        low[name], high[name] = reference.signal_range(name)
        non_negative[name] = low[name] >= 0.0
    editable = sorted(positives.names if signals is None else signals)
    for name in editable:
        if name not in positives.signals:
            raise ValueError(f"signals: {name!r} is not a signal of the positives")
    dt = positives.sample_period_s or 1.0
    return _Context(reference, dict(roles), dt, low, high, non_negative, editable)


def set_signal(ep: Episode, ctx: _Context, name: str, values: np.ndarray, span: slice) -> None:
    """Put ``values`` in as signal ``name`` (edited on ``span``) and recompute what follows from
    it, as the modes do: a speed re-derives acceleration, jerk and lateral acceleration; a yaw
    rate the lateral acceleration; a person's clearance the overall minima and the time to
    collision; a gap to the car ahead its time to collision."""
    roles = ctx.roles
    if name == roles.get("speed"):
        _set_speed(ep, ctx, values)
        return
    ep[name] = values
    if name == roles.get("yaw_rate") and "speed" in roles:
        _rederive(ep, ctx)
    elif name in (roles.get("ped_clearance"), roles.get("front_ped_clearance")):
        _clearance_follows(ep, ctx, span, shrunk=name)
    elif name == roles.get("lead_gap") and "closing_rate" in roles:
        _ttc_follows(ep, ctx, roles.get("ttc"), name, ep[roles["closing_rate"]], span)


def check_roles(roles: Mapping[str, str], signals: Sequence[str]) -> None:
    """Fail, naming it, on a role that is unknown or names a signal the corpus lacks."""
    for role, name in roles.items():
        if role not in ROLES:
            raise ValueError(
                f"roles: unknown role {role!r}; known roles: {', '.join(sorted(ROLES))}"
            )
        if name not in signals:
            raise ValueError(
                f"roles.{role}: signal {name!r} is not in the corpus (signals: "
                f"{', '.join(sorted(signals))}); fix the name or drop the role"
            )


def applicable_modes(roles: Mapping[str, str]) -> list[str]:
    """The generic modes, and every env-aware mode whose roles are all mapped."""
    return [name for name, (needs, _) in MODES.items() if all(r in roles for r in needs)]


def generate_negatives(
    positives: Demonstrations,
    *,
    roles: Mapping[str, str] | None = None,
    count: int = 5000,
    seed: int = 0,
    modes: Sequence[str] | None = None,
    signals: Sequence[str] | None = None,
    reference: Demonstrations | None = None,
) -> NegativeSet:
    """``count`` negatives, the modes taking turns, each from a random positive episode.

    :param roles: role -> signal name (see :data:`ROLES`); without it only generic modes apply.
    :param modes: restrict to these modes (default: every applicable one).
    :param signals: the signals the generic modes edit (default: all): the ones the formula
        may read, since an edit of a signal it may not read is no violation it could catch.
    :param reference: the demonstrations whose ranges and relations define a violation
        (default: ``positives``). Held-out negatives are edits of held-out episodes, but
        "beyond anything the demonstrator did" means the whole corpus: 100 held-out episodes
        alone reach a smaller jerk and come less close at speed than the demonstrator did, so
        edits past *their* extremes are often demonstrations of the search split.
    """
    roles = dict(roles or {})
    check_roles(roles, positives.names)
    usable = applicable_modes(roles)
    chosen = list(usable if modes is None else modes)
    for name in chosen:
        if name not in MODES:
            raise ValueError(f"unknown negative mode {name!r}; modes: {', '.join(MODES)}")
        if name not in usable:
            need = [r for r in MODES[name][0] if r not in roles]
            raise ValueError(f"negative mode {name!r} needs the role(s) {need} in the role map")
    if count < 1 or not chosen:
        raise ValueError("generate_negatives needs count >= 1 and at least one mode")
    ctx = edit_context(positives, roles, signals, reference)
    rng = np.random.default_rng(seed)
    episodes, ids, made = [], [], []
    for index in range(count):
        mode = chosen[index % len(chosen)]
        _, function = MODES[mode]
        for _attempt in range(32):
            source = int(rng.integers(len(positives)))
            ep = positives.episode(source)
            if mode == "pairing_shuffle":
                other = int(rng.integers(len(positives)))
                if other == source and len(positives) > 1:
                    continue
                edited = function(rng, ep, ctx, positives.episode(other))
            else:
                edited = function(rng, ep, ctx)
            if edited is not None:
                episodes.append(edited)
                ids.append(f"neg{index}-{mode}-{positives.episode_ids[source]}")
                made.append(mode)
                break
    if not episodes:
        raise DemonstrationsError("no mode applied to any positive episode")
    demos = Demonstrations.from_episodes(
        episodes, ids, sample_period_s=positives.sample_period_s, units=positives.units
    )
    return NegativeSet(demos, tuple(made))
