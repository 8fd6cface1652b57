# configs/mine/crowdnav.yaml at delta = 0.05 (evoplan mine --config configs/mine/crowdnav_delta05.yaml).
# With 99 calibration positives, delta = 0.01 takes the worst one's violation as the margin; at
# 0.05 it is the 5th worst. The search is the same (same seed, same corpus, same formula before
# the margin).
name: crowdnav_mined_delta05
corpus: results/mining_demos/crowdnav_train.npz
validation: results/mining_demos/crowdnav_val_unseen.npz
out: configs/formulas/crowdnav_mined_delta05.stl
report: results/mining_crowdnav_delta05.json
source: CrowdNavExpert with human-like variation on CrowdNav-v0 train episodes (evoplan collect)
miner:
  seed: 0
  delta: 0.05            # a new demonstration satisfies it w.p. >= 0.95
  calibration: 99        # positives the search never sees, for the conformal margin
  test_fraction: 0.2     # held out for the report
  negatives_per_positive: 17   # >= 5,000 negatives from 500 demonstrations
  # Atoms read the pedestrian and motion signals only: wall clearances are the layout's, not
  # the demonstrator's choice, and a wall clause in the shield masks the pedestrian ones.
  signals: [speed, accel, jerk, yaw_rate, lat_accel, cmd_steer, ped_clearance,
            front_ped_clearance, ped_ttc, crowd_count, ped_approach_rate]
  # The violation modes only: hold, time_shift and pairing_shuffle keep every sample a
  # demonstrator's (probes, not violations; see evoplan_gym/mining/negatives.py).
  negative_modes: [range_exceedance, speeding, harsh_braking, reckless_turn, lateral_swerve,
                   crowding_front, density_mismatch, close_pass, fast_ped_approach]
  roles:                 # which signal plays which part, for the env-aware negative modes
    speed: speed
    accel: accel
    jerk: jerk
    yaw_rate: yaw_rate
    lat_accel: lat_accel
    steer: cmd_steer
    ped_clearance: ped_clearance
    front_ped_clearance: front_ped_clearance
    min_clearance: min_clearance
    crowd_count: crowd_count
    approach_rate: ped_approach_rate
    ped_ttc: ped_ttc
  # Sentinels set these signals' D+ spread (5 m: nobody within sensing range; 10 s: nobody
  # closing in), so they are scaled by the range they matter in instead.
  scales: {ped_clearance: 1.0, front_ped_clearance: 1.0, ped_ttc: 2.0}
  screen_starts: 5
  max_clauses: 44
  population: 48
  generations: 30
  max_pairs: 240
  workers: 2
  time_limit_s: null    # all 30 generations, bit for bit on any machine
