# Mining Φ_mob for evoplan/Driving-v0 (evoplan mine --config configs/mine/driving.yaml).
# Demonstrations: python -m evoplan_gym.cli collect --env driving --split train --episodes 320 \
#   --out results/mining_demos/driving_train.npz   (the expert, varied margins, both layouts)
# Fit-for-use set: ... --split eval --episodes 80 --no-variation \
#   --out results/mining_demos/driving_eval_braking.npz   (the 40 eval routes of each layout,
#   the current expert: it plans with the predictor, whose braking-lead model moved its
#   trajectories a little; the train corpus is the one collected before it, kept: logs are
#   logs, and a corpus recollected with it, tried, mined a tighter formula that fell below the
#   fit-for-use bar on the grid routes)
name: driving_mined
corpus: results/mining_demos/driving_train.npz
validation: results/mining_demos/driving_eval_braking.npz
out: configs/formulas/driving_mined.stl
report: results/mining_driving.json
source: ExpertDriver with varied margins on Driving-v0 train routes, grid and single (evoplan collect)
miner:
  seed: 0
  delta: 0.01
  calibration: 99
  test_fraction: 0.2
  negatives_per_positive: 17   # >= 5,000 negatives from 500 demonstrations
  # The signals of the ego's own driving and what it answers to (the car ahead, the red light,
  # the limit), and the crossed-on-red flag: the shield's predictor computes it for every
  # candidate plan, so a clause on it steers. Without it, the only stop-on-red relation the
  # samples allow is weak: a decision is 1 s and each signal its worst tick, so a car running a
  # red line is within ~1 m of it for one sample at most, and the demonstrator also reaches red
  # lines at speed (timed to the green, or a yellow crossed with the next light red).
  # Not accel or jerk: the env reports each tick's largest-magnitude value over its physics
  # substeps, which an edited speed profile cannot re-derive, so an edit would leave them
  # inconsistent and a clause could catch the edit, not the violation.
  signals: [crossed_on_red, lead_closing_rate, lead_gap, light_red_ahead, red_stop_margin,
            speed, speed_over_limit, ttc]
  negative_modes: [range_exceedance, speeding, red_light_run, tailgating, ttc_squeeze]
  roles:
    speed: speed
    light_red: light_red_ahead
    stop_margin: red_stop_margin
    red_crossing: crossed_on_red
    lead_gap: lead_gap
    closing_rate: lead_closing_rate
    ttc: ttc
    speed_over_limit: speed_over_limit
  # Sentinels set these signals' D+ spread (200 m: no red light ahead; 100 m / 100 s: no car
  # ahead), so they are scaled by the range they matter in instead: ttc by the rules formula's
  # 2 s floor (at 10 s the one conformal margin loosened the ttc floor by 0.6 s, and 83% of the
  # ttc_squeeze negatives passed); the flag is 0 in every demonstration (no spread): 1.
  scales: {crossed_on_red: 1.0, red_stop_margin: 10.0, lead_gap: 20.0, ttc: 2.0}
  per_clause_margins: false   # one margin (weights from the search tail inflated the ttc one)
  implication_antecedents: [light_red_ahead, red_stop_margin]  # a | b written as !a -> b
  screen_starts: 4
  # Screen "G(a | F[0,1] b)" too: at a red line the car stops, or the light is green a tick
  # later (the expert reaches a line as it turns green).
  screen_windows: [1]
  max_clauses: 44
  population: 48
  generations: 30
  max_pairs: 432
  workers: 2
  time_limit_s: null    # no wall-clock cut: the shipped formula is what this config mines, bit for bit
