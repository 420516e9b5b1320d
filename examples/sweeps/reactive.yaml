# Replayed vs reactive people (human_model): how many of the replay collisions were the
# people's "fault" (a logged person walking into a robot that was not there)?
# Every predictor x policy runs the same seeded episodes under both variants (episode i
# resets with seed + i), so replay and reactive cells of one predictor and policy are
# paired episode by episode: paired.csv and report.md compare each cell with the `none`
# predictor of the same policy and variant, and each reactive cell with the replay cell of
# its own predictor and policy.
#   thor-sim evaluate examples/sweeps/reactive.yaml --out runs/reactive
predictors: [none, cvm, tf-agent-action, mtl-agent-action, oracle]
policies:
  - goal-seeker
  - predictive-mpc
  - ppo-cvm
n_episodes: 100
seed: 0
env:
  time_limit: 30.0        # [s]
  terminate_on_collision: true
variants:
  replay: {}
  reactive: {human_model: reactive}
gif: false
reference: [none, {variant: replay}]
