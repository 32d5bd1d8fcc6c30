# 2-D point navigation to goals ~ U(-0.5, 0.5)^2 (Finn et al. 2017, section 5.3 / cbfinn/maml_rl):
# meta-batch 20 tasks, 20 trajectories per task, horizon 100, alpha 0.1, TRPO max KL 0.01.
description: MAML-TRPO on 2-D point navigation (reference 2D-navigation setting)
algo: maml
family: point_goal
meta_batch_size: 20
trajs_per_task: 20
horizon: 100
num_iterations: 100
fast_lr: 0.1
num_inner_steps: 1
first_order: false
gamma: 0.99
gae_lambda: 1.0
max_kl: 0.01
cg_iters: 10
cg_damping: 1.0e-5
ls_backtrack_ratio: 0.8
ls_max_steps: 15
hidden_sizes: [100, 100]
init_std: 1.0
seed: 0
eval_interval: 10
eval_num_tasks: 40
eval_trajs_per_task: 20
eval_inner_steps: 3
eval_step_sizes: [0.1, 0.05]
checkpoint_interval: 10
# sampler workers: 1 (a point_goal step takes microseconds, less than a hand-off to a worker)
num_workers: 1
