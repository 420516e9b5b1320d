# The demo's predictive-mpc cells, each compared pair by pair with constant velocity
# instead of `none` (same 100 seeded episodes as `make demo`): do the learned forecasters
# beat cvm in the closed loop?
#   thor-sim evaluate examples/sweeps/mpc_vs_cvm.yaml --out runs/mpc-vs-cvm
predictors: [cvm, tf-agent-action, mtl-agent-action, oracle]
policies:
  - predictive-mpc
n_episodes: 100
seed: 0
env:
  time_limit: 30.0        # [s]
  terminate_on_collision: true
reference: cvm
gif: false
