# The shipped learned policy against the scripted ones on held-out episodes (seeds 5000-5099, never a training episode),
# all with cvm forecasts; every cell is compared pair by pair with predictive-mpc (the
# planner ppo-cvm starts from) and with the predictive sampler (paired.csv).
#   thor-sim evaluate examples/sweeps/learned_heldout.yaml --out runs/learned-heldout --workers 2
predictors: [cvm]
policies:
  - goal-seeker
  - predictive-sampler
  - predictive-mpc
  - ppo-cvm
n_episodes: 100
seed: 5000
env:
  time_limit: 30.0        # [s], as the demo
  terminate_on_collision: true
gif: false
reference: [cvm/predictive-mpc, cvm/predictive-sampler]
