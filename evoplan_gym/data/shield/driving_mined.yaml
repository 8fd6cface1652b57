# ShieldWrapper settings for evoplan/Driving-v0 with the shipped mined formula: driving.yaml's
# settings with the formula named by path, so its "# scales:" header is read (a --formula
# override passes the formula's text, which drops the header: the mined scales would be lost).
# Read by ShieldWrapper.from_config(env, "configs/shield/driving_mined.yaml", ...).
formula: ../formulas/driving_mined.stl   # mined from the expert's demonstrations (evoplan mine)
horizon: 5          # K, predicted decisions per candidate (5 s ahead)
alpha: 0.0          # policy-prior weight (the lapse driver exposes keyword probabilities)
beam_width: null    # null: single-step MPC; 4 to search keyword sequences
continuation: safe  # each keyword's plan: the keyword, then EMERGENCY_STOP (can it still stop after?)
decision: clause
on_fault: safe_action
profiles:
  default: null     # no gate: every predicted violation of the formula is vetoed
