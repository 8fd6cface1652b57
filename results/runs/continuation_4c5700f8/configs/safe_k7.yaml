# ShieldWrapper settings for evoplan/CrowdNav-v0 (the paper's appendix "Shield mechanism"),
# read strictly by ShieldWrapper.from_config(env, "configs/shield/crowdnav.yaml", profile=...).
formula: /work/wt/crowdshield4/configs/formulas/crowdnav_mined_delta05.stl
horizon: 7          # K, predicted steps per candidate (0.25 s each: 1.25 s ahead)
alpha: 0.0          # policy-prior weight; the paper uses 0.05 for a recurrent policy (PointNav)
beam_width: null    # null: single-step MPC; 4 to search action sequences
decision: clause    # unavoidable clauses (a wall inside a floor) do not mask avoidable ones
on_fault: safe_action
continuation: safe
# Imminence gates: veto only when some gate signal's minimum over the K predicted ticks is
# below its threshold (m, surface to surface). A gate changes decisions only below the floors
# the formula itself puts on those signals; above them, every predicted violation of those
# floors is already "imminent", and the gate only holds back vetoes of the other clauses
# (accel, jerk, approach rate) until something is that close.
profiles:
  default:          # veto a predicted violation only when a person or obstacle is this close
    min_clearance: 0.3
    front_ped_clearance: 0.3
  strict: null      # no gate: every predicted violation is vetoed (the paper's random policy)
