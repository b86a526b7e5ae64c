# Study 3 (cliff climber), environment 2: the same car and learner on a longer
# terrain with several hills (tdlab/MountainCarHills-v0: position in [-1.2, 4.0],
# velocity in [-0.09, 0.09], goal at the last peak).
#
# Choices where the study is silent (see docs/studies/mountaincar.md): two named
# terrains (three-hills, two-hills; tdlab.envs.terrain.NAMED_TERRAINS), 20 x 20
# bins over the longer range, a 500-step cap (the track is ~3x longer), 10 seeds,
# 100 greedy test episodes.
name: mountaincar-hills
description: "Study 3: tabular Q-learning on a multi-hill MountainCar (two terrains), default vs shaped reward"
env:
  id: tdlab/MountainCarHills-v0
  terrain: three-hills
  reward: default
  max_episode_steps: 500
features:
  kind: bins
  bins: [20, 20]
  low: [-1.2, -0.09]
  high: [4.0, 0.09]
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
  env.terrain: [three-hills, two-hills]
  env.reward: [default, shaped]
plots:
  window: 100
