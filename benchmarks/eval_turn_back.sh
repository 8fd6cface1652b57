#!/usr/bin/env bash
# CrowdNav's shipped shield with people predicted turning back too (the env's
# human_prediction: turn_back) on all 1,839 val_unseen episodes, for crowdnav-ppo and crowdnav-bc,
# beside the constant-velocity and social-force runs of benchmarks/eval_full_split.sh (run that
# first: it writes the off and MPC run files; the social-force ones are results/README.md's).
# Times PPO's MPC run both ways in this session (results/eval_full_turn_back_time.txt) and writes
# results/eval_full_<policy>_turn_back_prediction.{md,json}. Run files go to results/raw/full/.
#   bash benchmarks/eval_turn_back.sh
set -euo pipefail
raw=results/raw/full
turn_back='{"human_prediction": "turn_back"}'
{
  echo "# bash benchmarks/eval_turn_back.sh; load average before: $(cut -d' ' -f1-3 /proc/loadavg)"
  baseline=$(mktemp -d)/crowdnav_ppo_cv_timing.jsonl
  /usr/bin/time -f "ppo constant_velocity mpc (baseline, same session): %e s wall" \
    python -m evoplan_gym.cli eval --env crowdnav --policy crowdnav-ppo --shield crowdnav \
    --workers 2 --out "$baseline" 2>&1 | grep -v "ep/s" || true
  for name in ppo bc; do
    /usr/bin/time -f "$name turn_back mpc: %e s wall" python -m evoplan_gym.cli eval \
      --env crowdnav --policy "crowdnav-$name" --shield crowdnav --env-config "$turn_back" \
      --workers 2 --out "$raw/crowdnav_${name}_mined_delta05_mpc_turnback.jsonl" 2>&1 \
      | grep -v "ep/s" || true
  done
  echo "# load average after: $(cut -d' ' -f1-3 /proc/loadavg)"
} | tee results/eval_full_turn_back_time.txt
for name in ppo bc; do
  python -m evoplan_gym.cli compare "$raw/crowdnav_${name}_off.jsonl" \
    "$raw/crowdnav_${name}_mined_delta05_mpc.jsonl" \
    "$raw/crowdnav_${name}_mined_delta05_mpc_turnback.jsonl" \
    "$raw/crowdnav_${name}_mined_delta05_mpc_sfpred.jsonl" \
    --labels off 'mpc, constant-velocity humans' 'mpc, turn-back humans' 'mpc, social-force humans' \
    --paper --markdown "results/eval_full_${name}_turn_back_prediction.md" \
    --json "results/eval_full_${name}_turn_back_prediction.json" > /dev/null
done
