# Your predictor against constant velocity, pair by pair on the same seeded episodes,
# with the map-aware planner that turns forecasts into driving. Run from this directory
# (plugins import from the current directory, or from PYTHONPATH):
#   cd examples/plugins && thor-sim evaluate vs_cvm.yaml --out /tmp/my-predictor --workers 2
# Then read the verdicts on the console, in report.md or paired.csv's verdict column.
predictors:
  - cvm
  - lab_predictor:DampedVelocity   # your file : your class
policies:
  - predictive-mpc
n_episodes: 100
seed: 0
env:
  time_limit: 30.0        # [s]
  terminate_on_collision: true
reference: cvm            # compare every predictor with constant velocity
gif: false                # no animation (faster); see docs/formats.md
