# Recommended ShieldWrapper settings for evoplan/CrowdNav-v0 (the paper's appendix "Shield
# mechanism"). Pass them as keyword arguments:
#   ShieldWrapper(env, formula, **{k: v for k, v in cfg.items() if k in ("horizon", "window",
#                 "alpha", "beam_width")}, imminence=cfg["imminence"]["default"])
formula: configs/formulas/paper_scand.stl
horizon: 5        # K, predicted steps per candidate (0.25 s each: 1.25 s ahead)
window: 10        # W, observed ticks kept before the prediction
alpha: 0.0        # policy-prior weight; the paper uses 0.05 for a recurrent policy (PointNav)
beam_width: null  # null: single-step MPC; 4 to search action sequences
# Imminence gate: veto only when some signal's minimum over the K predicted ticks is below its
# threshold (m, surface to surface). The any-direction min_clearance term catches side humans
# crossing the path that the front cone misses. null disables the gate (every predicted
# violation is vetoed).
imminence:
  default:          # noisy or learned policies (the paper's 1.0 m for SPF and PointNav)
    min_clearance: 1.0
    front_ped_clearance: 1.0
    front_obstacle_clearance: 1.0
  privileged:       # policies that see ground-truth human positions (the paper's 0.7 m oracle)
    min_clearance: 0.7
    front_ped_clearance: 0.7
    front_obstacle_clearance: 0.7
  random: null      # a random policy: no gate, as in the paper
