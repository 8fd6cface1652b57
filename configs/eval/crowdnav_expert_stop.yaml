# evoplan eval --config configs/eval/crowdnav_expert_stop.yaml: the crowdnav-expert policy, shield stop, on the 60-episode val_unseen subset
# (1 episode from each of the 60 layouts). Results: results/eval_crowdnav_expert.md.
env: crowdnav
policy: crowdnav-expert
subset: val_unseen_60  # 1 per layout: the shielded expert runs ~4x longer
shield: configs/shield/crowdnav.yaml
profile: default
formula: configs/formulas/paper_scand.stl  # the paper's outdoor SCAND formula (the shield file now names the mined one)
shield_baseline: stop
out: results/runs/crowdnav_expert_stop.jsonl
