# The demo's predictive-mpc cells replayed on the TRAINING runs (builtin:train), where
# the learned predictors were trained: in sample on purpose (allow_in_sample), to
# measure how much an in-sample evaluation flatters them. Not paired with the demo
# (other recordings).
#   thor-sim evaluate examples/sweeps/demo_insample.yaml --out runs/demo-insample
predictors: [none, cvm, tf-agent-action, mtl-agent-action, oracle]
policies: [predictive-mpc]
n_episodes: 100
seed: 0
env:
  data: builtin:train
  time_limit: 30.0
  terminate_on_collision: true
allow_in_sample: true
gif: false
