# evoplan train ppo --env driving --config configs/train/driving_ppo.yaml
# PPO on Driving-v0's fast config (5 Hz, 5 ticks a decision, <= 15 vehicles), workers on the grid
# and the single intersection, its actor first behaviour-cloned from the expert driver.
env: driving
timesteps: 300000
seed: 0
n_envs: 2
frame_stack: 1
out_dir: runs/driving_ppo
checkpoint_every: 10000
eval_every: 50000
eval_episodes: 20
ppo:
  learning_rate: 5e-5
  n_steps: 512
  batch_size: 128
  n_epochs: 4
  clip_range: 0.1
  ent_coef: 0.001
pretrain:
  teacher: driving-expert
  episodes: 80
  epochs: 60
  value_epochs: 60
  demos_dir: runs/demos
