# predictive-mpc with and without its track memory (people who vanish from the
# observation kept 5 decisions along their last forecast), on the held-out episodes
# 5000-5099: each predictor's memory cell against its no-memory cell, pair by pair.
#   thor-sim evaluate examples/sweeps/mpc_memory.yaml --out runs/mpc-memory
predictors: [none, cvm, tf-agent-action, mtl-agent-action, oracle]
policies:
  - {name: predictive-mpc, label: mpc-no-memory, params: {memory_steps: 0}}
  - predictive-mpc
n_episodes: 100
seed: 5000
env:
  time_limit: 30.0        # [s]
  terminate_on_collision: true
reference: {policy: mpc-no-memory}
gif: false
