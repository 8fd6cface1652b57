# evoplan fit-predictor --config configs/predictors/crowdnav.yaml: a LearnedPredictor model for
# evoplan/CrowdNav-v0, fitted on train-split rollouts spread over its layouts (read strictly as a
# FitPredictorConfig; flags override keys). Behaviour: the forward-greedy policy with half of the
# steps random, so the data covers every action near people, where the shield decides.
env: crowdnav
split: train
out: results/predictors_learned_crowdnav.pt
episodes: 1000
policy: crowdnav-greedy
explore: 0.5
horizon: 5          # K of configs/shield/crowdnav.yaml
window: 4           # the last 4 signal samples (1 s): how fast clearances are closing
use_obs: true
hidden: 128
epochs: 30
seed: 0
