# The shipped learned policy against the scripted ones on the demo's episodes (seeds 0-99),
# all with cvm forecasts; every cell is compared pair by pair with predictive-mpc (the
# planner ppo-cvm starts from) and with the predictive sampler (paired.csv).
#   thor-sim evaluate examples/sweeps/learned_demo.yaml --out runs/learned-demo --workers 2
predictors: [cvm]
policies:
  - goal-seeker
  - predictive-sampler
  - predictive-mpc
  - ppo-cvm
n_episodes: 100
seed: 0
env:
  time_limit: 30.0        # [s], as the demo
  terminate_on_collision: true
gif: false
reference: [cvm/predictive-mpc, cvm/predictive-sampler]
