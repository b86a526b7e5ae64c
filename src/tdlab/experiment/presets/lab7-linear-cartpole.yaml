# Study 1 ("Lab 7"): linear Q-learning on CartPole with random-unit features.
#
# Choices where the study is silent (see docs/studies/lab7-linear-cartpole.md):
# - gamma 0.99, as in the study's measured reference runs.
# - learning rates 0.0005, 0.001, 0.002 and 0.004: the study's good range
#   (1e-3..3e-3) bracketed by a slower and a faster step.  Features are not
#   scaled by sqrt(2/100), so ||x||^2 is about 200 for cos units and the
#   effective step alpha*||x||^2 is 0.1 .. 0.8.
# - 500 training episodes: the study's cos runs reach the 100-step cap within 500.
# - 10 greedy test episodes after training.
name: lab7-linear-cartpole
description: "Study 1: linear Q-learning on CartPole (100-step cap) with 400 random cos/sigmoid/tanh units; learning rate x exploration sweep"
env:
  id: CartPole-v1
  max_episode_steps: 100
features:
  kind: random_units
  scales: [5.0, 2.0, 1.0, 0.5]
  units_per_scale: 100
  activation: cos
learner:
  kind: linear
  rule: q_learning
  alpha: 0.002
  gamma: 0.99
exploration:
  epsilon: 0.1
episodes: 500
seeds: 10
seed: 0
test_episodes: 10
grid:
  features.activation: [cos, sigmoid, tanh]
  learner.alpha: [0.0005, 0.001, 0.002, 0.004]
  exploration.epsilon:
    - 0.0
    - 0.1
    - {kind: exponential, init: 0.1, factor: 0.99, min: 0.001}
plots:
  learning_curves: {rows: features.activation, cols: exploration.epsilon, hue: learner.alpha}
