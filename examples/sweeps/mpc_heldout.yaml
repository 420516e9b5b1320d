# The demo's predictive-mpc cells on a second, held-out episode set (seeds 5000-5099):
# does the ordering of the predictors hold on episodes the demo never saw?
#   thor-sim evaluate examples/sweeps/mpc_heldout.yaml --out runs/mpc-heldout
predictors: [none, cvm, tf-agent-action, mtl-agent-action, oracle]
policies:
  - predictive-mpc
n_episodes: 100
seed: 5000
env:
  time_limit: 30.0        # [s]
  terminate_on_collision: true
gif: false
