# Study 4 (undergraduate thesis): collision avoidance for a two-wheeled robot.
#
# The thesis' settings: the arena of maps/thesis.yaml, 3 rays at -60, 0, +60 degrees
# (range 300 px, sampled every 4 px), the thesis discretisation (3 levels per ray,
# 5 distance levels, 2 angle levels), rewards -0.1 / +10 / -10, epsilon 0.1,
# alpha 0.015, gamma 0.8, 3,000 training episodes then 100 greedy test episodes.
# Choices where the thesis is silent (docs/studies/robot.md): a 1,000-step cap
# (truncation), Q0 = 0, 10 seeds.
name: robot-collision-avoidance
description: "Study 4: tabular Q-learning for a two-wheeled robot with 3 range rays reaching a target without hitting walls"
env:
  id: tdlab/CollisionAvoidance-v0
  rays: [-60, 0, 60]
  ray_range: 300
  ray_step: 4
  max_episode_steps: 1000
features:
  kind: bins
  preset: thesis
learner:
  kind: tabular
  rule: q_learning
  alpha: 0.015
  gamma: 0.8
  q_init: 0.0
exploration:
  epsilon: 0.1
episodes: 3000
seeds: 10
seed: 0
test_episodes: 100
