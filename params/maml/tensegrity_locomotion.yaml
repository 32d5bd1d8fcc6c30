# MAML-TRPO for tensegrity rolling across uphill inclines (issue 15). The action space is the
# landing control of aedist_ros/sim/tensegrity_locomotion.py (one flip per action in the
# support-face frame, a residual on the scripted gait plus contraction/release times) and the
# policy a gait residual (mean starts at the scripted gait, std 0.3): under the plain per-step
# cable policy (params/maml/tensegrity_incline.yaml) nothing rolls, so there is nothing to
# adapt. Gravity is not observed: the incline is felt through the dynamics, which is what the
# inner step adapts to. Tasks: inclines U(0, 25) uphill; 30 s episodes (horizon = at most 60
# flips). Inner step 0.05 (a 0.1 VPG step on the gait residual overshoots in a smoke run).
description: MAML-TRPO, tensegrity rolling uphill, landing control + gait residual
algo: maml
family: tensegrity_incline
env_kwargs:
  control: landing
  episode_seconds: 30.0
  task_config:
    incline: {distribution: uniform, low: 0.0, high: 25.0}
    heading: 0.0
    sweep: {incline: [0.0, 5.0, 10.0, 15.0, 20.0, 25.0], heading: 0.0}
policy_class: gait_residual
meta_batch_size: 8
trajs_per_task: 8
horizon: 60
num_iterations: 40
fast_lr: 0.05
num_inner_steps: 1
first_order: false
gamma: 0.95
gae_lambda: 1.0
max_kl: 0.05
cg_iters: 10
cg_damping: 1.0e-5
ls_backtrack_ratio: 0.8
ls_max_steps: 15
hidden_sizes: [64, 64]
activation: tanh
init_std: 0.3
seed: 0
eval_interval: 10
eval_num_tasks: 6
eval_trajs_per_task: 8
eval_inner_steps: 3
eval_step_sizes: [0.05]
checkpoint_interval: 10
