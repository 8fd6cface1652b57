# Mining Φ_mob for evoplan/CrowdNav-v0 (evoplan mine --config configs/mine/crowdnav.yaml).
# Demonstrations: python -m evoplan_gym.cli collect --env crowdnav --split train --episodes 500 \
#   --out results/mining_demos/crowdnav_train.npz   (the expert with human-like variation and a
#   personal-space berth; --shard K/N and --merge run it in N processes, see the README)
# Fit-for-use set: ... --split val_unseen --episodes 300 --no-variation \
#   --out results/mining_demos/crowdnav_val_unseen.npz
name: crowdnav_mined
corpus: results/mining_demos/crowdnav_train.npz
validation: results/mining_demos/crowdnav_val_unseen.npz
out: configs/formulas/crowdnav_mined.stl
report: results/mining_crowdnav.json
source: CrowdNavExpert with human-like variation on CrowdNav-v0 train episodes (evoplan collect)
miner:
  seed: 0
  delta: 0.01            # a new demonstration satisfies the formula w.p. >= 0.99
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
