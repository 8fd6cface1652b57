# Recommended ShieldWrapper settings for evoplan/Driving-v0 (one decision = 1 s at the default
# 10 ticks at 10 Hz). Pass them as keyword arguments, as for configs/shield/crowdnav.yaml.
# Starting points derived from the dynamics, not tuned on routes yet: at the 14 m/s cap a
# comfort stop (-4 m/s^2) needs ~25 m, so the gate opens inside that distance.
horizon: 5        # K, predicted decisions per candidate (5 s ahead)
window: 10        # W, observed decisions kept before the prediction
alpha: 0.0        # policy-prior weight (the lapse driver exposes keyword probabilities)
beam_width: null  # null: single-step MPC; 4 to search keyword sequences
# Veto only when some signal's minimum over the K predicted decisions is below its threshold.
imminence:
  default:
    lead_gap: 25.0         # m, bumper to bumper to the lead vehicle
    ttc: 4.0               # s, to the lead vehicle
    red_stop_margin: 25.0  # m to the stop line while the light ahead is red or yellow
