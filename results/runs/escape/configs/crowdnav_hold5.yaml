# ShieldWrapper settings for evoplan/CrowdNav-v0 (the paper's appendix "Shield mechanism"),
# read strictly by ShieldWrapper.from_config(env, "configs/shield/crowdnav.yaml", profile=...).
formula: ../../../../configs/formulas/crowdnav_mined_delta05.stl   # the shipped config with horizon 5, continuation hold (its previous settings)
# K, predicted steps per candidate (0.25 s each: 1.75 s ahead), from the robot's physics, not
# tuned on eval episodes: one step of the action, then K - 1 = 6 of braking, and from cruise
# (1.0 m/s at max_decel 0.7 m/s^2) the robot stops in 1.43 s <= 6 x 0.25 s.
horizon: 5
# Each candidate is its action once, then the safe action (STOP) for the rest: the certificate
# "after this step I can still stop"; when no action's backup plan is certified (someone is
# walking at the robot and stopping cannot avoid them), the held plans are candidates too, so
# the robot can get out of the way instead of freezing.
continuation: hold
alpha: 0.0          # policy-prior weight; the paper uses 0.05 for a recurrent policy (PointNav)
beam_width: null    # null: single-step MPC; 4 to search action sequences
decision: clause    # unavoidable clauses (a wall inside a floor) do not mask avoidable ones
on_fault: safe_action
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
