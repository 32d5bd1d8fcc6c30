# Per-incline rolling experts for the 6-bar tensegrity (issue 15): one decision per landing in
# the support-face frame (env control "landing", aedist_ros/sim/tensegrity_locomotion.py), a
# gait-residual policy whose zero action is the scripted gait (policy_class gait_residual, mean
# initialised at 0, std 0.3), 30 s episodes (horizon = at most 60 decisions). Why not the plain
# per-step cable policy (params/experts/tensegrity_incline.yaml): white noise on 24 cables at
# 20 Hz never holds a cable in long enough to flip, so its experts score what random actions do.
# Return = metres travelled along the heading (uphill) in 30 s, minus 0.4 m/s x 30 s (time cost,
# a constant shift that credits each flip with its own duration), minus 0.005 sum(a^2) per flip.
description: tensegrity rolling experts, landing control + gait residual, 30 s episodes
family: tensegrity_incline
env_kwargs: {control: landing, episode_seconds: 30.0}
policy_class: gait_residual
iterations: 80
trajs_per_task: 12
horizon: 60
gamma: 0.95
max_kl: 0.05
hidden_sizes: [64, 64]
activation: tanh
init_std: 0.3
seed: 0
keep_best: true
eval_trajs: 8
eval_seed: 0
lookup: nearest
grid:
  incline: [0.0, 5.0, 10.0, 15.0, 20.0, 24.0, 25.0, 30.0]
  heading: [0.0]
# gamma 0.95 (about twenty flips): a flip's progress is mostly its own action's doing, and the
# short horizon cuts the variance of 30 s returns; max_kl 0.05: the mean may move about 0.3 std per
# iteration (the speed-up lies in the two timing actions, about 1 unit away from 0).
