# Study 2 (robot-learning course): exploration and initialisation in tabular Q-learning
# on discretised CartPole.  Four cases, 10 seeds, 20,000 episodes each.
#
# Choices where the study is silent (see docs/studies/cartpole-exploration.md):
# - bins 6 x 6 x 8 x 8 over (x, x_dot, theta, theta_dot); bounds: x and theta at their
#   termination thresholds (+-2.4 m, +-0.21 rad), velocities clipped at +-3 m/s and
#   +-3.5 rad/s (velocities are unbounded; values outside fall into the edge bins).
# - alpha 0.1, gamma 0.99.
name: cartpole-exploration
description: "Study 2: tabular Q-learning on CartPole (200-step cap): constant eps, GLIE b=2221, greedy with Q0=0 and Q0=50; value heatmaps"
env:
  id: CartPole-v0
features:
  kind: bins
  bins: [6, 6, 8, 8]
  low: [-2.4, -3.0, -0.21, -3.5]
  high: [2.4, 3.0, 0.21, 3.5]
learner:
  kind: tabular
  rule: q_learning
  alpha: 0.1
  gamma: 0.99
  q_init: 0.0
exploration:
  epsilon: 0.2
episodes: 20000
seeds: 10
seed: 0
test_episodes: 100
snapshots: [0, 1, half, end]
cases:
  - {label: "constant eps=0.2", exploration.epsilon: 0.2, learner.q_init: 0.0}
  - {label: "GLIE b=2221", exploration.epsilon: {kind: glie, b: 2221}, learner.q_init: 0.0}
  - {label: "greedy, Q0=0", exploration.epsilon: 0.0, learner.q_init: 0.0}
  - {label: "greedy, Q0=50", exploration.epsilon: 0.0, learner.q_init: 50.0}
plots:
  value_heatmap: {x: 0, y: 2}
