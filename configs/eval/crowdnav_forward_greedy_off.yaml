# evoplan eval --config configs/eval/crowdnav_forward_greedy_off.yaml: the crowdnav-greedy policy, shield off, on the 120-episode val_unseen subset
# (2 episodes from each of the 60 layouts). Results: results/eval_crowdnav_forward_greedy.md.
env: crowdnav
policy: crowdnav-greedy
subset: val_unseen_120
out: results/runs/crowdnav_forward_greedy_off.jsonl
