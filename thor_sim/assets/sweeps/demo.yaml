# The main job (`make demo`): which predictor makes the robot safer?
# Every predictor x policy pair runs the same 100 seeded episodes (episode i uses
# reset(seed=seed + i)), so the comparisons are paired (paired.csv: each cell against the
# `none` predictor with the same policy). predictive-mpc plans on the forecasts;
# goal-seeker ignores them (its rows must not differ: the paired sanity check); ppo-cvm is
# the shipped learned policy (PPO, people-as-a-set extractor, trained with cvm forecasts).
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
gif:
  predictor: mtl-agent-action
  policy: predictive-mpc
  episode: 0
