# Smoke test: a tiny MAML-TRPO run on 2-D point navigation (a few seconds on 2 CPU cores).
# Every key is a field of aedist_ros.learn.config.MAMLConfig (documented there).
description: tiny end-to-end check of the MAML-TRPO trainer on point_goal
algo: maml
family: point_goal
meta_batch_size: 6
trajs_per_task: 8
horizon: 50
num_iterations: 4
fast_lr: 0.1
num_inner_steps: 1
hidden_sizes: [32, 32]
seed: 0
eval_interval: 2
eval_num_tasks: 4
eval_trajs_per_task: 4
eval_inner_steps: 1
checkpoint_interval: 2
# sampler workers: 1 (a point_goal step takes microseconds, less than a hand-off to a worker)
num_workers: 1
