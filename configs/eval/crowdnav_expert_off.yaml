# evoplan eval --config configs/eval/crowdnav_expert_off.yaml: the crowdnav-expert policy, shield off, on the 120-episode val_unseen subset
# (2 episodes from each of the 60 layouts). Results: results/eval_crowdnav_expert.md.
env: crowdnav
policy: crowdnav-expert
subset: val_unseen_120
out: results/runs/crowdnav_expert_off.jsonl
