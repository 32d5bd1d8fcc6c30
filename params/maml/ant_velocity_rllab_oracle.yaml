# The oracle of rllab's Ant target velocity, as the reference trains it (cbfinn/maml_rl
# maml_examples/cluster_trpo_ant.py on TfEnv(normalize(AntEnvOracle()))): one TRPO policy with
# the target velocity in its observation (env_kwargs task_in_observation: the 125-dim
# observation plus v_goal), trained over the whole task distribution U(0, 3) m/s. It serves
# every target velocity exactly (no grid). Reference: 107.9 over 40 test tasks (horizon 200).
# Multi-task TRPO with no inner step is train_maml's 'pretrain' algorithm:
#   train_maml --preset ant_velocity_rllab_oracle --out runs/ant_rllab/oracle_velocity
description: the contextual oracle of ant_velocity_rllab (TRPO, v_goal in the observation)
algo: pretrain                # multi-task TRPO, no inner step (the reference's oracle is TRPO)
family: ant_velocity_rllab    # normalised actions (std 1 = +-150 N m), 0.02 s RK4
env_kwargs:
  task_in_observation: true   # obs = rllab's 125 values + v_goal (the reference's AntEnvOracle)
meta_batch_size: 10           # target velocities per iteration, each with its own baseline fit
trajs_per_task: 10            # 10 x 10 x 200 = 20 000 steps per iteration (reference batch_size)
horizon: 200                  # steps per trajectory (reference max_path_length 200)
fill_steps: false             # as the committed oracle was trained (rllab's unit would be true)
num_iterations: 2000          # TRPO iterations (reference n_itr 2000: 40 M steps)
fast_lr: 0.1                  # unused here (no inner step); the eval's adaptation step size
num_inner_steps: 1            # ignored by 'pretrain' (no inner step)
first_order: false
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
eval_interval: 0              # no in-training adaptation protocol (the oracle is not adapted)
eval_num_tasks: 40            # held-out test tasks when evaluated (reference: 40)
eval_trajs_per_task: 20       # trajectories per test task
eval_inner_steps: 0           # the oracle row is its step-0 return
eval_step_sizes: [0.1]
checkpoint_interval: 100      # iter_NNNNNN checkpoints (last and best every iteration)
