"""A code policy's record hash covers exactly the sources that define it."""

from __future__ import annotations

from evoplan_gym.policies.registry import _policy_sources, code_policy_sha256


def test_each_code_policy_hashes_its_own_modules_and_not_the_others() -> None:
    crowd = _policy_sources("crowdnav-expert")
    drive = _policy_sources("driving-lapse")
    assert {"crowdnav_experts", "features", "base"} <= crowd.keys()
    assert {"driving_drivers", "driving_signals", "base"} <= drive.keys()
    # editing the Driving drivers must not make CrowdNav expert run files refuse to resume
    assert "driving_drivers" not in crowd and "crowdnav_experts" not in drive
    # the learned policies' training code is not part of any expert's definition
    assert not {"train", "bc", "sb3_policy"} & (crowd.keys() | drive.keys())


def test_the_loader_is_part_of_the_hash() -> None:
    # the lapse driver's per-route seeding lives in its loader, not in driving_drivers.py
    assert "route_id" in _policy_sources("driving-lapse")[""]
    assert code_policy_sha256("driving-lapse") != code_policy_sha256("crowdnav-expert")
