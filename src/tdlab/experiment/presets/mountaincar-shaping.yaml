# Study 3 explained (docs/studies/mountaincar.md, "Which difference makes the study's
# observation"): the study's own parameters (alpha 0.1, gamma 0.9, epsilon 0.5, 8,000
# episodes, 20 x 20 bins, Q0 ~ U(-2, 0)) on MountainCar-v0 and on the three-hills terrain,
# crossing the reward (default, the study's shaped reward, potential-based shaping)
# with how the learner treats the time limit (bootstrap, or terminal as old Gym code did).
name: mountaincar-shaping
description: "Study 3 explained: reward (default, shaped, potential-based) x time limit (bootstrap, terminal) on MountainCar-v0 and the hills"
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
cases:
  - {label: MountainCar-v0}
  - label: three-hills
    env.id: tdlab/MountainCarHills-v0
    env.terrain: three-hills
    env.max_episode_steps: 500
    features.low: [-1.2, -0.09]
    features.high: [4.0, 0.09]
grid:
  env.reward: [default, shaped, potential]
  learner.truncation: [bootstrap, terminal]
plots:
  window: 100
  learning_curves: {rows: case, cols: learner.truncation, hue: env.reward}
