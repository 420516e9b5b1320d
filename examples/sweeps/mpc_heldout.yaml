# The demo's predictive-mpc cells on a second, held-out episode set (seeds 5000-5399):
# does the ordering of the predictors hold on episodes the demo never saw?
# Every cell is compared pair by pair with `none` and with `cvm` (paired.csv).
#   thor-sim evaluate examples/sweeps/mpc_heldout.yaml --out runs/mpc-heldout --workers 2
predictors: [none, cvm, tf-agent-action, mtl-agent-action, oracle]
policies:
  - predictive-mpc
n_episodes: 400
seed: 5000
env:
  time_limit: 30.0        # [s]
  terminate_on_collision: true
gif: false
reference: [none, cvm]
