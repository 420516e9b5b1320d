# A fixed list of normalised robot actions (unicycle: [speed, turn rate] in [-1, 1]),
# one per 0.4 s step; values outside [-1, 1] are clipped by the environment. The episode
# ends when the list runs out (truncated) unless the goal or a collision ends it first.
# Here the robot drives west along the upper aisle and stops for two steps to let a walking
# visitor pass (without the stop it runs into them); the list runs out 8 s in, short of the goal.
data: builtin:eval
layout: null
recording: THOR-Magni_SYN_SC3A_R4.csv
start_time: 130.0
time_limit: 20.0
robot_start: [4.25, 2.47, -3.071]
goal: [-6.6, 1.7]
predictor: cvm
actions:
  - [0.5, 0.0]
  - [1.0, 0.0]
  - [1.0, 0.0]
  - [1.0, 0.1]
  - [1.0, 0.1]
  - [1.0, 0.0]
  - [1.0, -0.1]
  - [1.0, -0.1]
  - [1.0, 0.0]
  - [1.0, 0.0]
  - [0.5, 0.0]
  - [0.0, 0.0]
  - [0.0, 0.0]
  - [1.0, 0.0]
  - [1.0, 0.0]
  - [1.0, 0.0]
  - [1.5, 0.0]
  - [1.0, 0.0]
  - [1.0, 0.0]
  - [1.0, 0.0]
seed: 0
