# Ant forward/backward on rllab's Ant (aedist_ros/AntRllab-v0, family ant_direction_rllab): the
# reference's environment and settings (cbfinn/maml_rl maml_examples/cluster_maml_trpo_ant.py on
# TfEnv(normalize(AntEnvRandDirec())); see aedist_ros/sim/ant_rllab.py for the env conventions).
# Reference result (horizon 200, 40 test tasks): 8.7 -> 499.2 after one step, oracle 524.8.
description: MAML-TRPO on rllab's Ant forward/backward, the reference's settings
algo: maml
family: ant_direction_rllab   # normalised actions (std 1 = +-150 N m), 0.02 s RK4, 125-dim obs
env_kwargs: {}                # the env's defaults are rllab's; nothing to set
meta_batch_size: 40           # tasks per meta-iteration (reference meta_batch_size 40)
trajs_per_task: 40            # trajectories per task and step (reference fast_batch_size 40)
horizon: 200                  # steps per trajectory (reference max_path_length 200)
fill_steps: true              # rllab's batch unit: trajs x horizon steps per task, whole episodes
num_iterations: 500           # meta-iterations (reference n_itr 800; results reported at 500-800)
fast_lr: 0.1                  # inner VPG step size alpha (reference fast_learning_rate 0.1)
num_inner_steps: 1            # one inner step during meta-training (reference num_grad_updates 1)
first_order: false            # second-order MAML (reference default)
gamma: 0.99                   # discount (reference discount 0.99)
gae_lambda: 1.0               # Monte-Carlo returns minus the linear baseline (reference gae 1)
max_kl: 0.01                  # TRPO mean-KL bound (reference step_size 0.01)
cg_iters: 10                  # conjugate-gradient iterations (rllab ConjugateGradientOptimizer)
cg_damping: 1.0e-5            # KL-Hessian damping (rllab reg_coeff 1e-5)
ls_backtrack_ratio: 0.8       # line-search shrink factor (rllab backtrack_ratio 0.8)
ls_max_steps: 15              # line-search tries (rllab max_backtracks 15)
hidden_sizes: [100, 100]      # Gaussian MLP policy, ReLU (reference hidden_sizes (100, 100))
init_std: 1.0                 # initial action std: +-150 N m exploration under normalize()
seed: 0                       # master seed
eval_interval: 25             # evaluate 0-3 adaptation steps every 25 meta-iterations
eval_num_tasks: 40            # held-out test tasks (reference: 40)
eval_trajs_per_task: 20       # trajectories per test task and step
eval_inner_steps: 3           # report after 0..3 steps (reference table)
# (the reference's own direction test used 40 trajectories and 0.1, then 0.001 per step:
# adapt_maml --reference-protocol measures that; results/maml_ant_direction_rllab)
eval_step_sizes: [0.1, 0.05]  # 0.1 first, then 0.05 (the reference's velocity test protocol)
checkpoint_interval: 25       # iter_NNNNNN checkpoints (last and best every iteration)
