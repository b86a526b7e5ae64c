# Study 4 on the thesis robot's own sensors: five ultrasonic rays at -90, -45, 0, +45, +90 degrees
# (right to left; the hardware's forward, ±45° and ±90° sensors), everything else as
# robot-collision-avoidance (the thesis arena, range 300 px sampled every 4 px, the thesis
# discretisation: 3 levels per ray, 5 distance levels, 2 angle levels; rewards -0.1 / +10 / -10,
# epsilon 0.1, alpha 0.015, gamma 0.8, 3,000 training episodes then 100 greedy test episodes,
# a 1,000-step cap, Q0 = 0, 10 seeds).  Its exported policy drives the robot with the default
# drive configuration (docs/robot-hardware.md, examples/robot/).
name: robot-thesis-hardware
description: "Study 4 on the thesis robot's hardware: tabular Q-learning with its 5 ultrasonic rays (0°, ±45°, ±90°) reaching a target without hitting walls"
env:
  id: tdlab/CollisionAvoidance-v0
  rays: [-90, -45, 0, 45, 90]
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
