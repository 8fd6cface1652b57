# evoplan train bc --env driving --config configs/train/driving_bc.yaml
# The stateless 256x256 MLP cloned from the expert driver on the 80 train routes (both layouts,
# fast config), plus one DAgger round.
env: driving
teacher: driving-expert
episodes: 80
dagger_rounds: 1
dagger_beta: 0.5
dagger_episodes: 80
epochs: 60
batch_size: 256
learning_rate: 1e-3
seed: 0
out: runs/driving_bc/driving_bc.pt
demos_dir: runs/demos
chunk: 80
