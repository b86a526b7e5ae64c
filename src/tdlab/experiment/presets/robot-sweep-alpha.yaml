# Study 4 sweep: the step size alpha from 0.025 to 0.15 in 6 steps (the thesis' range);
# everything else as robot-collision-avoidance.
name: robot-sweep-alpha
description: "Study 4: the robot with alpha swept from 0.025 to 0.15 (6 values); cumulative successes, test success rate"
env: {id: tdlab/CollisionAvoidance-v0, rays: [-60, 0, 60], ray_range: 300, ray_step: 4, max_episode_steps: 1000}
features: {kind: bins, preset: thesis}
learner: {kind: tabular, rule: q_learning, alpha: 0.015, gamma: 0.8, q_init: 0.0}
exploration: {epsilon: 0.1}
episodes: 3000
seeds: 10
seed: 0
test_episodes: 100
grid:
  learner.alpha: [0.025, 0.05, 0.075, 0.1, 0.125, 0.15]
