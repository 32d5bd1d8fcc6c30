# The main job's meta-policy: a small MAML-TRPO run on tensegrity inclines, trained inside the
# main job so its checkpoint is always one the project's own trainer made (about a minute on
# 2 CPU cores). Every key is a field of aedist_ros.learn.config.MAMLConfig.
description: small tensegrity incline meta-policy for the main job (README command 1)
algo: maml
family: tensegrity_incline
meta_batch_size: 4
trajs_per_task: 4
horizon: 60
num_iterations: 4
fast_lr: 0.1
num_inner_steps: 1
hidden_sizes: [32, 32]
init_std: 0.5
seed: 0
eval_interval: 4
eval_num_tasks: 2
eval_trajs_per_task: 2
eval_inner_steps: 1
checkpoint_interval: 2
# sampler workers (processes, this one included; null: every core this process may use)
num_workers: null
