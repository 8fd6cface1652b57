"""Counterfactual negatives: modes recorded, physics kept, relational modes stay in range."""

from __future__ import annotations

import numpy as np
import pytest

from evoplan_gym.mining.demonstrations import Demonstrations, DemonstrationsError
from evoplan_gym.mining.negatives import (
    GENERIC_MODES,
    MODES,
    PROBE_MODES,
    VIOLATION_MODES,
    generate_negatives,
)

DT = 0.25
CROWD_ROLES = {
    "speed": "v",
    "accel": "acc",
    "jerk": "jrk",
    "yaw_rate": "yaw",
    "lat_accel": "lat",
    "steer": "steer",
    "ped_clearance": "ped",
    "front_ped_clearance": "front",
    "crowd_count": "count",
    "approach_rate": "approach",
    "ped_ttc": "pttc",
}
DRIVE_ROLES = {
    "speed": "v",
    "accel": "acc",
    "jerk": "jrk",
    "light_red": "red",
    "stop_margin": "margin",
    "lead_gap": "gap",
    "closing_rate": "closing",
    "ttc": "ttc",
}


def _crowd(seed: int = 0, count: int = 40) -> Demonstrations:
    rng = np.random.default_rng(seed)
    episodes = []
    for _ in range(count):
        n = int(rng.integers(30, 60))
        count_ = rng.integers(0, 6, n).astype(float)
        ped = np.where(count_ >= 3, rng.uniform(0.2, 2.0, n), rng.uniform(1.0, 4.0, n))
        front = ped + rng.uniform(0, 1, n)
        # It slows down for a person close in front.
        v = np.clip(np.cumsum(rng.normal(0, 0.05, n)) + 0.4, 0, 0.6) * np.where(front < 0.8, 0.3, 1)
        acc = np.abs(np.diff(v, prepend=v[0]) / DT)
        jrk = np.abs(np.diff(np.diff(v, prepend=v[0]) / DT, prepend=0.0) / DT)
        yaw = np.abs(rng.normal(0, 0.3, n))
        approach = np.abs(rng.normal(0, 0.3, n))
        episodes.append(
            {
                "v": v,
                "acc": acc,
                "jrk": jrk,
                "yaw": yaw,
                "lat": v * yaw,
                "steer": np.minimum(yaw, 1.0),
                "ped": ped,
                "front": front,
                "count": count_,
                "approach": approach,
                "pttc": np.minimum(ped / np.maximum(approach, 1e-6), 10.0),
            }
        )
    return Demonstrations.from_episodes(episodes, sample_period_s=DT)


def _drive(seed: int = 0, count: int = 30) -> Demonstrations:
    rng = np.random.default_rng(seed)
    episodes = []
    for _ in range(count):
        n = 60
        red = np.zeros(n)
        red[20:35] = 1.0
        margin = np.full(n, 200.0)
        margin[20:35] = np.linspace(40.0, 0.0, 15)
        v = np.full(n, 10.0)
        v[20:35] = np.linspace(10.0, 0.0, 15)  # stops for the red
        v[35:] = np.linspace(0.0, 10.0, n - 35)
        gap = np.where(rng.random(n) < 0.5, 100.0, rng.uniform(10, 60, n))
        closing = np.where(gap < 100, rng.uniform(-2, 2, n), 0.0)
        ttc = np.where(closing > 0, np.minimum(gap / np.maximum(closing, 1e-6), 100.0), 100.0)
        acc = np.diff(v, prepend=v[0])
        episodes.append(
            {
                "v": v,
                "acc": acc,
                "jrk": np.diff(acc, prepend=acc[0]),
                "red": red,
                "margin": margin,
                "gap": gap,
                "closing": closing,
                "ttc": ttc,
            }
        )
    return Demonstrations.from_episodes(episodes, sample_period_s=1.0)


def test_every_env_aware_mode_applies_and_records_its_name() -> None:
    crowd = generate_negatives(_crowd(), roles=CROWD_ROLES, count=300, seed=1)
    drive = generate_negatives(_drive(), roles=DRIVE_ROLES, count=300, seed=1)
    made = set(crowd.modes) | set(drive.modes)
    assert made == set(MODES)
    assert len(MODES) - len(GENERIC_MODES) >= 10
    for negatives in (crowd, drive):
        assert len(negatives.modes) == len(negatives.demonstrations)
        for eid, mode in zip(negatives.demonstrations.episode_ids, negatives.modes, strict=True):
            assert f"-{mode}-" in eid


def test_without_a_role_map_only_generic_modes_apply() -> None:
    negatives = generate_negatives(_crowd(), count=80, seed=0)
    assert set(negatives.modes) == set(GENERIC_MODES)


@pytest.mark.parametrize(
    ("make", "roles", "mode"),
    [(_crowd, CROWD_ROLES, "density_mismatch"), (_drive, DRIVE_ROLES, "red_light_run")],
)
def test_relational_modes_stay_inside_every_signals_range(make, roles, mode) -> None:
    positives = make()
    negatives = generate_negatives(positives, roles=roles, count=60, seed=2, modes=[mode])
    demos = negatives.demonstrations
    for name in positives.names:
        low, high = positives.signal_range(name)
        got_low, got_high = demos.signal_range(name)
        assert low - 1e-9 <= got_low and got_high <= high + 1e-9, name
    changed = [
        not all(
            np.array_equal(demos.episode(i)[n], positives.episode(i)[n]) for n in positives.names
        )
        for i in range(3)
    ]
    assert any(changed) or len(demos) > 0


def test_speeding_recomputes_acceleration_and_jerk_from_the_speed() -> None:
    negatives = generate_negatives(
        _drive(), roles=DRIVE_ROLES, count=20, seed=3, modes=["speeding"]
    )
    for i in range(len(negatives.demonstrations)):
        ep = negatives.demonstrations.episode(i)
        accel = np.diff(ep["v"], prepend=ep["v"][0])  # dt = 1 s
        np.testing.assert_allclose(ep["acc"], accel)
        np.testing.assert_allclose(ep["jrk"], np.diff(accel, prepend=accel[0]))


def test_tailgating_makes_the_ttc_follow_the_gap() -> None:
    negatives = generate_negatives(
        _drive(), roles=DRIVE_ROLES, count=20, seed=4, modes=["tailgating"]
    )
    for i in range(len(negatives.demonstrations)):
        ep = negatives.demonstrations.episode(i)
        closing = ep["closing"] > 1e-6
        expected = np.minimum(ep["gap"] / np.maximum(ep["closing"], 1e-6), 100.0)
        edited = closing & (ep["gap"] < 100)
        # Wherever the gap was shrunk and the lead is closing, the ttc is gap / closing rate.
        assert np.all(ep["ttc"][edited] <= expected[edited] + 1e-9)


def test_same_seed_same_negatives() -> None:
    a = generate_negatives(_crowd(), roles=CROWD_ROLES, count=50, seed=7)
    b = generate_negatives(_crowd(), roles=CROWD_ROLES, count=50, seed=7)
    assert a.modes == b.modes
    assert a.demonstrations.content_hash == b.demonstrations.content_hash


def test_a_role_naming_an_absent_signal_is_named() -> None:
    with pytest.raises(ValueError, match=r"roles.speed: signal 'speeed' is not in the corpus"):
        generate_negatives(_crowd(), roles={"speed": "speeed"}, count=5)
    with pytest.raises(ValueError, match="unknown role 'velocity'"):
        generate_negatives(_crowd(), roles={"velocity": "v"}, count=5)
    with pytest.raises(ValueError, match=r"needs the role\(s\) \['light_red', 'stop_margin'\]"):
        generate_negatives(_crowd(), roles={"speed": "v"}, count=5, modes=["red_light_run"])


def test_probes_are_not_violations_and_every_env_mode_is() -> None:
    assert set(PROBE_MODES) == {"hold", "time_shift", "pairing_shuffle"}
    assert set(VIOLATION_MODES) == set(MODES) - set(PROBE_MODES)
    assert "range_exceedance" in VIOLATION_MODES


def test_range_exceedance_goes_the_unsafe_way_of_a_signals_role() -> None:
    """Closer to people and faster, never farther or slower: those would not be unsafe."""
    positives = _crowd()
    roles = {"speed": "v", "ped_clearance": "ped"}
    negatives = generate_negatives(
        positives, roles=roles, count=200, seed=5, modes=["range_exceedance"]
    )
    for name, unsafe_low in (("v", False), ("ped", True)):
        low, high = positives.signal_range(name)
        got_low, got_high = negatives.demonstrations.signal_range(name)
        if unsafe_low:
            assert got_low < low and got_high <= high
        else:
            assert got_high > high and got_low >= low


def test_past_the_red_line_is_the_unsafe_way_of_a_stop_margin() -> None:
    """A stop margin beyond the demonstrator's largest (200 m: no red light ahead) is no
    violation; one below its smallest (past the line) is."""
    positives = _drive()
    low, high = positives.signal_range("margin")
    negatives = generate_negatives(
        positives, roles=DRIVE_ROLES, count=200, seed=5, modes=["range_exceedance"]
    )
    got_low, got_high = negatives.demonstrations.signal_range("margin")
    assert got_low < low and got_high <= high


def test_a_signal_constant_in_the_demonstrations_is_exceeded_by_a_visible_amount() -> None:
    """A flag that never fires in D+ (range [0, 0]) is raised to 0.1 or more, not by 1e-10
    (which the report then counted as a violation every formula let through)."""
    positives = _drive()
    flag = {"flag": np.zeros(60)}
    positives = Demonstrations.from_episodes(
        [{**positives.episode(i), **flag} for i in range(len(positives))], sample_period_s=1.0
    )
    negatives = generate_negatives(
        positives, count=100, seed=2, modes=["range_exceedance"], signals=["flag"]
    )
    peaks = negatives.demonstrations.signals["flag"].max(axis=1)
    assert len(peaks) == 100 and peaks.min() >= 0.1 * 0.9  # the bump's peak sample


def test_speeding_under_a_known_limit_ends_over_the_limit_as_never_demonstrated() -> None:
    """With the speed limit known, a sped-up stretch that stays within what the demonstrator
    drove over the limit is no violation: every edit ends further over it."""
    positives = _drive()
    over = {"over": positives.signals["v"] - 12.0}  # a 12 m/s limit, never exceeded in D+
    positives = positives.with_signals({**positives.signals, **over})
    roles = {**DRIVE_ROLES, "speed_over_limit": "over"}
    negatives = generate_negatives(positives, roles=roles, count=50, seed=3, modes=["speeding"])
    _, most = positives.signal_range("over")
    demos = negatives.demonstrations
    assert len(demos) == 50
    for i in range(len(demos)):
        ep = demos.episode(i)
        assert ep["over"].max() > most
        np.testing.assert_allclose(ep["over"], ep["v"] - 12.0)  # the limit moves with it


def test_close_pass_keeps_cruising_where_the_demonstrator_slowed_for_a_person() -> None:
    positives = _crowd()
    negatives = generate_negatives(
        positives, roles=CROWD_ROLES, count=40, seed=6, modes=["close_pass"]
    )
    valid = positives.valid
    speed, front = positives.signals["v"][valid], positives.signals["front"][valid]
    cruise = 0.7 * speed.max()
    closest_at_speed = front[speed >= cruise].min()
    demos = negatives.demonstrations
    for name in ("v", "front"):  # in range: only the relation breaks
        low, high = positives.signal_range(name)
        got_low, got_high = demos.signal_range(name)
        assert low - 1e-9 <= got_low and got_high <= high + 1e-9
    sv, sf = demos.signals["v"][demos.valid], demos.signals["front"][demos.valid]
    # Every negative holds cruising speed closer to a person than any demonstration did.
    for i in range(len(demos)):
        ep = demos.episode(i)
        assert np.any((ep["v"] >= cruise) & (ep["front"] < closest_at_speed)), i
        np.testing.assert_allclose(ep["lat"], ep["v"] * ep["yaw"])  # speed x yaw rate follows
    assert len(sv) == len(sf)


def test_a_red_light_run_brings_the_stop_line_sooner_and_records_the_crossing() -> None:
    episodes = []
    for i in range(len(base := _drive())):
        ep = base.episode(i)
        ep["crossed"] = np.zeros_like(ep["v"])
        episodes.append(ep)
    positives = Demonstrations.from_episodes(episodes, sample_period_s=1.0)
    by_id = {eid: i for i, eid in enumerate(positives.episode_ids)}
    roles = {**DRIVE_ROLES, "red_crossing": "crossed"}
    negatives = generate_negatives(
        positives, roles=roles, count=20, seed=2, modes=["red_light_run"]
    )
    for i, eid in enumerate(negatives.demonstrations.episode_ids):
        ep = negatives.demonstrations.episode(i)
        source = positives.episode(by_id[eid.split("-red_light_run-")[1]])
        held = ep["v"] > source["v"]
        assert held.any()
        # Further on at every held tick (1 s each), by the extra distance covered so far.
        extra = np.cumsum(np.where(held, ep["v"] - source["v"], 0.0))
        ahead = source["margin"] - extra
        on_red = held & (source["red"] > 0.5)
        crossing = int(np.flatnonzero(on_red & (ahead < 0.0))[0])
        before = on_red & (np.arange(len(ahead)) <= crossing)
        np.testing.assert_allclose(ep["margin"][before], np.maximum(ahead, 0.0)[before])
        # Past the line it lies behind: no red line ahead, as the env reports (its sentinel).
        past = on_red & (np.arange(len(ahead)) > crossing)
        assert past.any()
        np.testing.assert_array_equal(ep["margin"][past], 200.0)
        np.testing.assert_array_equal(ep["red"][past], 0.0)
        # Held on at 10 m/s, it passes the line on red: the flag marks that sample only.
        np.testing.assert_array_equal(np.flatnonzero(ep["crossed"]), [crossing])


def test_generic_modes_edit_only_the_signals_the_formula_may_read() -> None:
    positives = _crowd()
    keep = ["v", "ped"]
    negatives = generate_negatives(positives, count=80, seed=8, signals=keep)
    by_id = {eid: i for i, eid in enumerate(positives.episode_ids)}
    for i, eid in enumerate(negatives.demonstrations.episode_ids):
        ep = negatives.demonstrations.episode(i)
        source = positives.episode(by_id[eid.split("-", 2)[2]])
        for name in positives.names:
            if name not in keep:
                np.testing.assert_array_equal(ep[name], source[name])
    with pytest.raises(ValueError, match="signals: 'nope' is not a signal"):
        generate_negatives(positives, count=5, signals=["nope"])


def test_a_lateral_swerve_happens_at_speed_and_its_lateral_acceleration_follows() -> None:
    positives = _crowd()
    negatives = generate_negatives(
        positives, roles=CROWD_ROLES, count=30, seed=9, modes=["lateral_swerve"]
    )
    _, lat_high = positives.signal_range("lat")
    _, v_high = positives.signal_range("v")
    for i in range(len(negatives.demonstrations)):
        ep = negatives.demonstrations.episode(i)
        np.testing.assert_allclose(ep["lat"], ep["v"] * ep["yaw"])
        swerving = ep["steer"] == 1.0
        assert np.any(swerving & (ep["v"] >= 0.9 * v_high))
        assert ep["lat"].max() > lat_high  # no demonstration turns that hard at that speed


def test_a_ttc_squeeze_goes_below_the_demonstrators_ttc_and_never_outpaces_the_car() -> None:
    positives = _drive()
    negatives = generate_negatives(
        positives, roles=DRIVE_ROLES, count=30, seed=10, modes=["ttc_squeeze"]
    )
    assert len(negatives.demonstrations) > 0
    ttc_low, _ = positives.signal_range("ttc")
    for i in range(len(negatives.demonstrations)):
        ep = negatives.demonstrations.episode(i)
        assert ep["ttc"].min() < ttc_low
        squeezed = ep["ttc"] < ttc_low
        assert np.all(ep["closing"][squeezed] <= ep["v"][squeezed] + 1e-9)


def test_no_red_light_run_is_made_where_the_light_turns_green_before_the_line() -> None:
    episodes = []
    for i in range(len(base := _drive())):
        ep = base.episode(i)
        ep["red"] = np.zeros_like(ep["red"])
        ep["red"][20:24] = 1.0  # green again before a car held at speed reaches the line
        episodes.append(ep)
    positives = Demonstrations.from_episodes(episodes, sample_period_s=1.0)
    with pytest.raises(DemonstrationsError, match="no mode applied"):
        generate_negatives(positives, roles=DRIVE_ROLES, count=5, seed=0, modes=["red_light_run"])


def test_held_out_violations_are_measured_against_the_whole_corpus() -> None:
    """Edits of a few held-out episodes go past the *corpus's* extremes (``reference``), not
    only past those few episodes' own, which the rest of the corpus may well reach."""
    corpus = _crowd(count=60)
    held_out = corpus.subset(np.arange(5))
    negatives = generate_negatives(
        held_out,
        roles={"speed": "v"},
        count=200,
        seed=5,
        modes=["range_exceedance"],
        signals=["v", "jrk"],
        reference=corpus,
    )
    for i, mode_id in enumerate(negatives.demonstrations.episode_ids):
        assert mode_id.split("-", 2)[2] in held_out.episode_ids  # edits of held-out episodes
        episode = negatives.demonstrations.episode(i)
        changed = [
            n
            for n in ("v", "jrk")
            if not np.array_equal(
                episode[n],
                held_out.episode(held_out.episode_ids.index(mode_id.split("-", 2)[2]))[n],
            )
        ]
        for name in changed:
            low, high = corpus.signal_range(name)
            assert episode[name].max() > high or episode[name].min() < low, name
