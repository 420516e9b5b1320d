# The same crossing as crossing_goal_seeker.yaml, with the predictive sampler planning
# against the logged future of every person (the oracle predictor: an upper bound): it
# circles while the people pass, then crosses, never inside anyone's intimate zone (0.45 m).
data: builtin:eval
layout: null
recording: THOR-Magni_SYN_SC3A_R4.csv
start_time: 168.0
time_limit: 30.0
robot_start: [5.48, -1.57, -2.932]
goal: [-0.88, -2.93]
predictor: oracle
policy:
  name: predictive-sampler
seed: 0
