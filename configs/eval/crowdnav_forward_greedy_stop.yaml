# evoplan eval --config configs/eval/crowdnav_forward_greedy_stop.yaml: the crowdnav-greedy policy, shield stop, on the 120-episode val_unseen subset
# (2 episodes from each of the 60 layouts). Results: results/eval_crowdnav_forward_greedy.md.
env: crowdnav
policy: crowdnav-greedy
subset: val_unseen_120
shield: configs/shield/crowdnav.yaml
profile: default
formula: configs/formulas/paper_scand.stl  # the paper's outdoor SCAND formula (the shield file now names the mined one)
shield_baseline: stop
out: results/runs/crowdnav_forward_greedy_stop.jsonl
