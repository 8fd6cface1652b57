# Shield settings for multi_crowdnav_v0 (evoplan_gym.wrappers.multi_shield), read strictly by
# PriorityShield.from_config / IndependentShields.from_config(env, path, profile=...): one
# ShieldWrapper decision per robot, with configs/shield/crowdnav.yaml's settings.
formula: ../formulas/multi_crowdnav.stl   # crowdnav_pedestrian plus the same floors towards other robots
horizon: 5          # K, predicted steps per candidate (0.25 s each: 1.25 s ahead)
alpha: 0.0
beam_width: null    # null: single-step MPC
decision: clause
on_fault: safe_action
profiles:
  default:          # veto a predicted violation only when a person, obstacle or robot is this close
    min_clearance: 0.3
    front_ped_clearance: 0.3
    robot_clearance: 0.3
  strict: null      # no gate: every predicted violation is vetoed
