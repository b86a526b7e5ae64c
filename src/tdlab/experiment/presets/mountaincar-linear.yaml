# Linear Q-learning on MountainCar-v0 as the well-known teaching notebook does it
# ("Q-Learning with Value Function Approximation", Denny Britz's reinforcement-learning
# repository): scikit-learn's StandardScaler fitted on 10,000 samples of the
# observation space, four RBFSamplers (gamma 5, 2, 1, 0.5; 100 components each),
# one SGDRegressor per action with a constant learning rate of 0.01, epsilon 0,
# gamma 1.  Here: the same features (random units with the RBFSampler factor on
# the standardised observation), the same step size, beside the Fourier basis
# and a grid of radial basis functions.  Choices where the notebook is silent or
# differs (see docs/studies/mountaincar-linear.md): a 1,000-step cap, 100
# episodes, 20 seeds, 10 greedy test episodes.
name: mountaincar-linear
description: "Linear Q-learning on MountainCar-v0: the notebook's StandardScaler + 4 RBFSamplers (alpha 0.01, eps 0, gamma 1) beside Fourier and RBF features; steps per episode, cost-to-go"
env:
  id: MountainCar-v0
  max_episode_steps: 1000
features:
  kind: random_units
  scales: [5.0, 2.0, 1.0, 0.5]
  units_per_scale: 100
  activation: cos
  rbf_sampler_scale: true
  normalize: {kind: standardize, samples: 10000}
learner:
  kind: linear
  rule: q_learning
  alpha: 0.01
  gamma: 1.0
exploration:
  epsilon: 0.0
episodes: 100
seeds: 20
seed: 0
test_episodes: 10
cases:
  - label: notebook (4 RBFSamplers x 100, standardized)
  - label: Study 1's random units on the raw observation
    features.rbf_sampler_scale: false
    features.normalize: none
    learner.alpha: 0.0002
  - label: fourier order 5, alpha_i = alpha/|c_i|
    features: {kind: fourier, order: 5, step_sizes: inverse_norm}
    learner.alpha: 0.01
  - label: rbf 10 x 10 grid
    features: {kind: rbf, centres: 10}
    learner.alpha: 0.05
