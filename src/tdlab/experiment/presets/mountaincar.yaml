# Study 3 (cliff climber), environment 1: tabular Q-learning on MountainCar-v0.
#
# The study's settings: 20 x 20 bins over (position, velocity), alpha 0.1,
# gamma 0.9, epsilon 0.5, 8,000 episodes, Q0 ~ Uniform(-2, 0), and the two reward
# variants (default: -1 per step, 0 on reaching the goal; shaped: position + 0.5
# per step, +1 on reaching the goal).  Choices where the study is silent (see
# docs/studies/mountaincar.md): Gymnasium's 200-step cap, 10 seeds, 100 greedy
# test episodes, Q-table snapshots before and after training for the Q-value maps.
name: mountaincar
description: "Study 3: tabular Q-learning on MountainCar-v0 (20x20 bins), default vs shaped reward; Q-value maps, videos"
env:
  id: MountainCar-v0
  reward: default
features:
  kind: bins
  bins: [20, 20]
  low: [-1.2, -0.07]
  high: [0.6, 0.07]
learner:
  kind: tabular
  rule: q_learning
  alpha: 0.1
  gamma: 0.9
  q_init: {kind: uniform, low: -2.0, high: 0.0}
exploration:
  epsilon: 0.5
episodes: 8000
seeds: 10
seed: 0
test_episodes: 100
snapshots: [0, end]
grid:
  env.reward: [default, shaped]
plots:
  window: 100
