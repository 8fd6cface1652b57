# ShieldWrapper settings for evoplan/Driving-v0 (one decision = 1 s at the default 10 ticks at
# 10 Hz), read strictly by ShieldWrapper.from_config(env, "configs/shield/driving.yaml", ...).
formula: ../formulas/driving_rules_strict.stl   # hand-written rules (red_stop_margin), relative to this file
horizon: 5          # K, predicted decisions per candidate (5 s ahead)
alpha: 0.0          # policy-prior weight (the lapse driver exposes keyword probabilities)
beam_width: null    # null: single-step MPC; 4 to search keyword sequences
continuation: safe  # each keyword's plan: the keyword, then EMERGENCY_STOP (can it still stop
                    # after?); holding a latched keyword for K runs every red and overshoots
                    # every limit, so the shield vetoed ~95% of decisions and stalled the expert
decision: clause
on_fault: safe_action
profiles:
  default: null     # no gate: every predicted violation of the rules is vetoed
  # Veto only close to the lead vehicle or a red light: at the 14 m/s cap a comfort stop
  # (-4 m/s^2) needs ~25 m. These sit above the formula's floors (lead_gap >= 4 m, ttc >= 2 s),
  # so they only let speed-over-limit violations through far from both.
  near:
    lead_gap: 25.0         # m, bumper to bumper to the lead vehicle
    ttc: 4.0               # s, to the lead vehicle
    red_stop_margin: 25.0  # m to the stop line while the light ahead is red or yellow
