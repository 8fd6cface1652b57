# evoplan eval --config configs/eval/crowdnav_ppo_turn_back_mpc.yaml: crowdnav-ppo under the
# shipped MPC shield (configs/shield/crowdnav.yaml, its mined formula) with the env predicting
# people turning back too, on all 1,839 val_unseen episodes; pair it with the unshielded run
# (evoplan eval --env crowdnav --policy crowdnav-ppo --out results/raw/full/crowdnav_ppo_off.jsonl).
# Results: results/eval_full_ppo_turn_back_prediction.md (bash benchmarks/eval_turn_back.sh).
env: crowdnav
policy: crowdnav-ppo
env_config:
  human_prediction: turn_back  # walking on, or turned back at any moment (see README, CrowdNav-v0)
shield: crowdnav
workers: 2
out: results/raw/full/crowdnav_ppo_mined_delta05_mpc_turnback.jsonl
