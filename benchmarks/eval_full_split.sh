#!/usr/bin/env bash
# The full val_unseen paired run of one CrowdNav policy (issue 15's 15-minute bar: 1,839 episodes
# x 2 conditions on 2 cores, timed: off and MPC), then the STOP-on-veto baseline, all with the
# shipped shield config (the mined formula); the run files go to results/raw/ (git-ignored, ~3 MB each),
# the table to results/eval_full_<policy>.{md,json,png}, the timing to results/eval_full_<policy>_time.txt.
#   bash benchmarks/eval_full_split.sh crowdnav-ppo
set -euo pipefail
policy=${1:-crowdnav-ppo}
name=${policy#crowdnav-}
raw=results/raw/full
timing=results/eval_full_${name}_time.txt
mkdir -p "$raw"
{
  echo "# bash benchmarks/eval_full_split.sh $policy; load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
  start=$(date +%s.%N)
  /usr/bin/time -f "off: %e s wall, %U s user, %S s sys" python -m evoplan_gym.cli eval --env crowdnav \
    --policy "$policy" --workers 2 --out "$raw/crowdnav_${name}_off.jsonl" 2>&1 | grep -v "ep/s" || true
  /usr/bin/time -f "mpc: %e s wall, %U s user, %S s sys" python -m evoplan_gym.cli eval --env crowdnav \
    --policy "$policy" --shield crowdnav --workers 2 \
    --out "$raw/crowdnav_${name}_mined_delta05_mpc.jsonl" 2>&1 | grep -v "ep/s" || true
  end=$(date +%s.%N)
  echo "total: $(echo "$end - $start" | bc) s wall; load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
} | tee "$timing"
python -m evoplan_gym.cli eval --env crowdnav --policy "$policy" --shield crowdnav \
  --shield-baseline stop --workers 2 --out "$raw/crowdnav_${name}_mined_delta05_stop.jsonl" \
  2>&1 | grep -v "ep/s" || true
python -m evoplan_gym.cli compare "$raw/crowdnav_${name}_off.jsonl" \
  "$raw/crowdnav_${name}_mined_delta05_stop.jsonl" "$raw/crowdnav_${name}_mined_delta05_mpc.jsonl" \
  --labels off stop mpc --paper \
  --markdown "results/eval_full_${name}.md" --json "results/eval_full_${name}.json" \
  --figure "results/eval_full_${name}.png"
