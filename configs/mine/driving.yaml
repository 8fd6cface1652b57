# Mining Φ_mob for evoplan/Driving-v0 (evoplan mine --config configs/mine/driving.yaml).
# Demonstrations: python -m evoplan_gym.cli collect --env driving --split train --episodes 320 \
#   --out results/mining_demos/driving_train.npz   (the expert, varied margins, both layouts)
# Fit-for-use set: ... --split eval --episodes 80 --no-variation \
#   --out results/mining_demos/driving_eval.npz   (the 40 eval routes of each layout)
name: driving_mined
corpus: results/mining_demos/driving_train.npz
validation: results/mining_demos/driving_eval.npz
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
  # the limit); not the crossed-on-red flag: the flag would catch a red-light run by itself,
  # and the stop-on-red rule must be said in what the shield can steer (speed near a red line).
  # Not accel or jerk: the env reports each tick's largest-magnitude value over its physics
  # substeps, which an edited speed profile cannot re-derive, so an edit would leave them
  # inconsistent and a clause could catch the edit, not the violation.
  signals: [lead_closing_rate, lead_gap, light_red_ahead, red_stop_margin, speed,
            speed_over_limit, ttc]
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
  # ahead), so they are scaled by the range they matter in instead.
  scales: {red_stop_margin: 10.0, lead_gap: 20.0, ttc: 10.0}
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
  time_limit_s: 240     # the shipped search ran all 30 generations; null: bit for bit anywhere
