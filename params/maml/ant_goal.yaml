# Ant goal position (g ~ U(-3, 3)^2), the seed paper's 'target pose goal'; same budget as
# the velocity task (meta-batch 40, 20 trajectories per task, horizon 200).
description: MAML-TRPO on Ant goal position
algo: maml
family: ant_goal
meta_batch_size: 40
trajs_per_task: 20
horizon: 200
# the reference Ant convention: actions are torques in N m (range +-150, so the initial std
# of 1.0 explores with +-1 N m) and one action lasts 0.02 s (aedist_ros/sim/ant.py)
env_kwargs: {action_scale: 150.0, frame_skip: 2}
num_iterations: 500
fast_lr: 0.1
num_inner_steps: 1
hidden_sizes: [100, 100]
init_std: 1.0
seed: 0
eval_interval: 25
eval_num_tasks: 40
eval_trajs_per_task: 20
eval_inner_steps: 3
eval_step_sizes: [0.1, 0.05]
checkpoint_interval: 25
# sampler workers (processes, this one included; null: every core this process may use)
num_workers: null
