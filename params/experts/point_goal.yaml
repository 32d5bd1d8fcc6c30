# Per-task experts (oracles) for 2-D point navigation, trained from scratch with single-task TRPO
# (aedist_ros/learn/experts.py). Every key is a field of ExpertConfig (documented there).
# Measured on the 2-core dev machine: about 10 s per expert, returns near the optimum (about
# -0.5 for a goal 0.4 away). Horizon 100 matches params/maml/point_goal.yaml.
description: single-task TRPO experts for point_goal (oracle row of adapt_maml)
family: point_goal
iterations: 100
trajs_per_task: 20
horizon: 100
max_kl: 0.05          # larger trust region than MAML's 0.01: one task, fast convergence
hidden_sizes: [64, 64]
init_std: 0.2         # actions are clipped to +-0.1; a smaller initial std converges faster
seed: 0
keep_best: true
eval_trajs: 20
eval_seed: 0
# goals are continuous: train one expert per requested task (cheap here) instead of using the
# nearest grid expert; the grid below is what `train_experts --tasks all` trains
lookup: exact
grid:
  goal: {product: [[-0.4, -0.2, 0.0, 0.2, 0.4], [-0.4, -0.2, 0.0, 0.2, 0.4]]}
# sampler workers: 1 (a point_goal step takes microseconds, less than a hand-off to a worker)
num_workers: 1
