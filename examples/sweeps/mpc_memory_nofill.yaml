# mpc_memory.yaml with gap_fill off: people vanish during their tracking gaps, as
# before gap_fill existed (predictive-mpc with and without its track memory, held-out
# episodes 5000-5099, paired).
#   thor-sim evaluate examples/sweeps/mpc_memory_nofill.yaml --out runs/mpc-memory-nofill
predictors: [none, cvm, tf-agent-action, mtl-agent-action, oracle]
policies:
  - {name: predictive-mpc, label: mpc-no-memory, params: {memory_steps: 0}}
  - predictive-mpc
n_episodes: 100
seed: 5000
env:
  gap_fill: 0.0
  time_limit: 30.0        # [s]
  terminate_on_collision: true
reference: {policy: mpc-no-memory}
gif: false
