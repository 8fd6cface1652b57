# evoplan train ppo --env crowdnav --config configs/train/crowdnav_ppo.yaml
# PPO with memory (the last 4 frames, each CrowdNav-v0's vector plus the route hint), its actor
# first behaviour-cloned from the privileged expert on 150 train episodes spread over all 150
# layouts, its value head fitted to their returns; then PPO on the train split, 2 workers.
env: crowdnav
timesteps: 2000000
seed: 0
n_envs: 2
frame_stack: 4
out_dir: runs/crowdnav_ppo
checkpoint_every: 20000
eval_every: 100000
eval_episodes: 60
ppo:
  learning_rate: 5e-5
  n_steps: 1024
  batch_size: 256
  n_epochs: 4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.1
  ent_coef: 0.001
  net_arch: [256, 256]
pretrain:
  teacher: crowdnav-expert
  episodes: 150
  epochs: 30
  value_epochs: 30
  demos_dir: runs/demos
