# Ant target velocity (v_goal ~ U(0, 3)), reference settings of cbfinn/maml_rl:
# meta-batch 40 tasks, 20 trajectories per task, horizon 200, alpha 0.1, TRPO max KL 0.01.
description: MAML-TRPO on Ant target velocity, reference settings
algo: maml
family: ant_velocity
meta_batch_size: 40
trajs_per_task: 20
horizon: 200
# the reference Ant convention: actions are torques in N m (range +-150, so the initial std
# of 1.0 explores with +-1 N m) and one action lasts 0.02 s (aedist_ros/sim/ant.py)
env_kwargs: {action_scale: 150.0, frame_skip: 2}
num_iterations: 500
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
eval_interval: 25
eval_num_tasks: 40
eval_trajs_per_task: 20
eval_inner_steps: 3
eval_step_sizes: [0.1, 0.05]
checkpoint_interval: 25
# sampler workers (processes, this one included; null: every core this process may use)
num_workers: null
