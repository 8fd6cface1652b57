# The shield of configs/shield/crowdnav.yaml for LearnedPredictor(CrowdNav-v0, SignalModel.load('results/predictors_learned_crowdnav.pt')), model sha256 aab4f5c047d40f3cbd32680c3a1d4c158ca203442fdb25090e3c9f24b9dd48d1, its predictions bounded by predictors_learned_bounds.json (sha256 6891b5dfd04a4924155101a150c3595b7a5bb60ef3588dc4baebeb886d1c85de). Written by benchmarks/predictors_learned.py.
# ShieldWrapper settings for evoplan/CrowdNav-v0 (the paper's appendix "Shield mechanism"),
# read strictly by ShieldWrapper.from_config(env, "configs/shield/crowdnav.yaml", profile=...).
formula: ../configs/formulas/paper_scand.stl   # relative to this file
horizon: 5          # K, predicted steps per candidate (0.25 s each: 1.25 s ahead)
alpha: 0.0          # policy-prior weight; the paper uses 0.05 for a recurrent policy (PointNav)
beam_width: null    # null: single-step MPC; 4 to search action sequences
decision: clause    # unavoidable clauses (a wall inside a floor) do not mask avoidable ones
on_fault: safe_action
# Imminence gates: veto only when some gate signal's minimum over the K predicted ticks is
# below its threshold (m, surface to surface). A gate changes decisions only below the floors
# the formula itself puts on those signals (paper_scand: clearances >= ~0.5 m); above them,
# every predicted violation is already "imminent" and the gate is the same as none.
profiles:
  default:          # veto a predicted violation only when a person or obstacle is this close
    min_clearance: 0.3
    front_ped_clearance: 0.3
  strict: null      # no gate: every predicted violation is vetoed (the paper's random policy)
