# 6-bar tensegrity locomotion on inclines (the seed paper's new environment). No reference
# MAML settings exist; judgment: horizon 200 as for the Ant, a smaller batch (the tensegrity
# simulation is slower per step and the task space is one-dimensional in the incline), 300
# meta-iterations, evaluation on 20 test inclines.
description: MAML-TRPO on tensegrity incline locomotion (project setting)
algo: maml
family: tensegrity_incline
meta_batch_size: 20
trajs_per_task: 10
horizon: 200
num_iterations: 300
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
eval_interval: 20
eval_num_tasks: 20
eval_trajs_per_task: 10
eval_inner_steps: 3
eval_step_sizes: [0.1, 0.05]
checkpoint_interval: 20
# sampler workers (processes, this one included; null: every core this process may use)
num_workers: null
