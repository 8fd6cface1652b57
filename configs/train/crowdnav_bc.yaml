# evoplan train bc --env crowdnav --config configs/train/crowdnav_bc.yaml
# The shipped crowdnav-bc: the stateless 256x256 MLP cloned from the shipped PPO policy's
# decisions on 150 train episodes spread over all 150 layouts (one each), then one DAgger round of
# 150 more (the MLP executes its own action half the time). --teacher crowdnav-expert clones the
# privileged expert instead.
env: crowdnav
teacher: crowdnav-ppo
episodes: 150
dagger_rounds: 1
dagger_beta: 0.5
dagger_episodes: 150
epochs: 40
batch_size: 512
learning_rate: 1e-3
seed: 0
out: runs/crowdnav_bc/crowdnav_bc.pt
demos_dir: runs/demos
