# ShieldWrapper settings for evoplan/Driving-v0: driving.yaml with the least intrusive substitute.
# With continuation: safe the emergency stop is certified whenever any keyword is and is always
# the most robust, so the default substitute (robust) turns every veto into EMERGENCY_STOP, the
# same as STOP-on-veto. substitute: nearest takes the certified keyword nearest the vetoed one
# in the order ACCELERATE, COAST, BRAKE, EMERGENCY_STOP (a vetoed COAST brakes when braking is
# enough). Read by ShieldWrapper.from_config(env, "configs/shield/driving_nearest.yaml", ...).
formula: ../formulas/driving_rules_strict.stl   # hand-written rules (red_stop_margin), relative to this file
horizon: 5          # K, predicted decisions per candidate (5 s ahead)
alpha: 0.0          # policy-prior weight (the lapse driver exposes keyword probabilities)
beam_width: null    # null: single-step MPC; 4 to search keyword sequences
continuation: safe  # each keyword's plan: the keyword, then EMERGENCY_STOP (can it still stop after?)
substitute: nearest # among certified keywords, the one nearest the vetoed keyword
decision: clause
on_fault: safe_action
profiles:
  default: null     # no gate: every predicted violation of the rules is vetoed
