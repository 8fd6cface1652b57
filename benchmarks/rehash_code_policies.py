"""Carry run files of code policies over to the per-policy source hash, where that is truthful.

Until commit 254a68b a code policy's ``policy_sha256`` (crowdnav-expert, driving-lapse, ...)
hashed every source file of ``evoplan_gym/policies``; now it hashes the sources that define
that policy (:func:`evoplan_gym.policies.registry.code_policy_sha256`). A run file made with
the old definition refuses its own resume command, although the policy did not change.

This script rewrites such records only when it can show the policy is the same: the record's
hash must equal the old definition computed at ``--commit`` (so the record was made with that
commit's policies package), and every policies source except ``registry.py`` (whose change was
this very hash refactor, plus the loaders' common signature) must be byte-identical between
that commit and the working tree. The record's ``condition_sha256`` is recomputed; episodes,
metrics and everything else are left as they are. Files written via temp + rename.

    python benchmarks/rehash_code_policies.py --commit c082205 results/runs/**/*.jsonl
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
from pathlib import Path

from evoplan_gym.atomic_io import atomic_write
from evoplan_gym.eval.records import canonical_sha256
from evoplan_gym.policies.registry import _CODE_POLICIES, code_policy_sha256

PACKAGE = "evoplan_gym/policies"


def _git(*args: str) -> bytes:
    return subprocess.run(["git", *args], check=True, capture_output=True).stdout


def old_hash(commit: str) -> str:
    """The old whole-package hash of the policies sources at ``commit``."""
    names = sorted(
        n
        for n in _git("ls-tree", "--name-only", commit, f"{PACKAGE}/").decode().split()
        if n.endswith(".py")
    )
    digest = hashlib.sha256()
    for name in names:
        digest.update(Path(name).name.encode() + b"\0" + _git("show", f"{commit}:{name}"))
    return digest.hexdigest()


def unchanged_since(commit: str) -> list[str]:
    """The policies sources that differ between ``commit`` and the working tree, bar the
    registry (empty: the code policies are the same)."""
    changed = _git("diff", "--name-only", commit, "--", f"{PACKAGE}/").decode().split()
    return [name for name in changed if name.endswith(".py") and not name.endswith("registry.py")]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--commit", required=True, help="the commit the records were made at")
    parser.add_argument("files", nargs="+", type=Path)
    args = parser.parse_args()
    changed = unchanged_since(args.commit)
    if changed:
        raise SystemExit(f"policies sources changed since {args.commit}: {changed}; rerun instead")
    before = old_hash(args.commit)
    for path in args.files:
        lines = path.read_text(encoding="utf-8").splitlines()
        out, rewritten = [], 0
        for line in lines:
            record = json.loads(line)
            condition = record.get("condition", {})
            if condition.get("policy") in _CODE_POLICIES and condition["policy_sha256"] == before:
                condition["policy_sha256"] = code_policy_sha256(condition["policy"])
                record["condition_sha256"] = canonical_sha256(condition)
                line = json.dumps(record, separators=(",", ":"), allow_nan=False)  # as records.py
                rewritten += 1
            out.append(line)
        if rewritten:
            atomic_write(path, "\n".join(out) + "\n")
            print(f"{path}: {rewritten} of {len(lines)} records rehashed")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
