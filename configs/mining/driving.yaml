# Mining Φ_mob for evoplan/Driving-v0 (evoplan mine --config configs/mining/driving.yaml).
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
  # Every signal but the crossed-on-red flag: the flag would catch a red-light run by itself,
  # and the stop-on-red rule must be said in what the shield can steer (speed near a red line).
  signals: [accel, dist_to_stop_line, in_intersection, jerk, lane_speed_limit, lead_closing_rate,
            lead_gap, light_red_ahead, red_stop_margin, speed, speed_over_limit, target_speed, ttc]
  negative_modes: [range_exceedance, speeding, harsh_braking, red_light_run, tailgating,
                   ttc_squeeze]
  roles:
    speed: speed
    accel: accel
    jerk: jerk
    light_red: light_red_ahead
    stop_margin: red_stop_margin
    red_crossing: crossed_on_red
    lead_gap: lead_gap
    closing_rate: lead_closing_rate
    ttc: ttc
  implication_antecedents: [light_red_ahead, red_stop_margin]  # a | b written as !a -> b
  screen_starts: 4
  max_clauses: 44
  population: 48
  generations: 30
  max_pairs: 240
  workers: 2
  time_limit_s: 240
