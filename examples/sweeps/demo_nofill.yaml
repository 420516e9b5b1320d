# The demo's predictive-mpc cells with gap_fill off (people vanish during their
# tracking gaps); the same seeds 0-99 as the demo, so episode i pairs with the demo's.
#   thor-sim evaluate examples/sweeps/demo_nofill.yaml --out runs/demo-nofill
predictors: [none, cvm, tf-agent-action, mtl-agent-action, oracle]
policies: [predictive-mpc]
n_episodes: 100
seed: 0
env:
  time_limit: 30.0
  terminate_on_collision: true
  gap_fill: 0.0
gif: false
