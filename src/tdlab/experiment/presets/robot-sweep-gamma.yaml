# Study 4 sweep: the discount gamma from 0.7 to 0.9 (the thesis' range) in 5 values;
# everything else as robot-collision-avoidance.
name: robot-sweep-gamma
description: "Study 4: the robot with gamma swept from 0.7 to 0.9; cumulative successes, test success rate"
env: {id: tdlab/CollisionAvoidance-v0, rays: [-60, 0, 60], ray_range: 300, ray_step: 4, max_episode_steps: 1000}
features: {kind: bins, preset: thesis}
learner: {kind: tabular, rule: q_learning, alpha: 0.015, gamma: 0.8, q_init: 0.0}
exploration: {epsilon: 0.1}
episodes: 3000
seeds: 10
seed: 0
test_episodes: 100
grid:
  learner.gamma: [0.7, 0.75, 0.8, 0.85, 0.9]
