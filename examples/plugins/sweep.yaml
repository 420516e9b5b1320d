# Plugins in a sweep: run from this directory (plugins import from the current
# directory, or from PYTHONPATH):
#   cd examples/plugins && thor-sim evaluate sweep.yaml --out /tmp/plugin-sweep --workers 2
# The plugin modules' source is part of each record's fingerprint: edit a plugin and a
# resumed sweep refuses the stale records. A name here calls only a plugin (a class or
# function of your own files, a marked one or an entry point: docs/plugins.md).
predictors:
  - cvm
  - lab_predictor:DampedVelocity
policies:
  - goal-seeker
  - name: lab_policy:make_cautious
    label: cautious
    params: {caution_distance: 2.5}
n_episodes: 2
seed: 0
env:
  time_limit: 8.0        # [s]
  n_people: 4
  terminate_on_collision: false
gif: false
