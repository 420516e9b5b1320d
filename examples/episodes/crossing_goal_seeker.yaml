# A robot crosses the lab right to left through the visitors and carriers walking the lower
# aisle, driving straight for its goal (goal-seeker ignores people): it gets there, passing
# within centimetres of a visitor. Forecasts come from constant velocity.
data: builtin:eval    # the built-in warehouse's evaluation runs (null: the same)
layout: null          # the shipped THÖR-MAGNI lab layout
recording: THOR-Magni_SYN_SC3A_R4.csv
start_time: 168.0     # [s] on the recording clock (0.4 s grid)
time_limit: 30.0        # [s] episode time limit
robot_start: [5.48, -1.57, -2.932]   # x [m], y [m], heading [rad]
goal: [-0.88, -2.93]                 # x [m], y [m]
predictor: cvm
policy:
  name: goal-seeker
seed: 0
