# Oracles for rllab's Ant target velocity (family ant_velocity_rllab), v_goal in [0, 3] m/s:
# single-task TRPO on a 0.25 m/s grid (13 tasks); a task off the grid uses the nearest grid
# expert (off by at most 0.125 m/s). The reference's oracle (cluster_trpo_ant.py, AntEnvOracle)
# is one TRPO policy with v_goal in its observation, 20 000 steps per iteration, n_itr 2000.
description: single-task TRPO oracles for ant_velocity_rllab on a 0.25 m/s grid
family: ant_velocity_rllab
env_kwargs: {}           # rllab's conventions are the env's defaults
iterations: 500          # TRPO iterations per grid task
trajs_per_task: 100      # trajectories per iteration (reference: 20 000 steps, 100 x 200)
horizon: 200             # steps per trajectory (reference max_path_length 200)
max_kl: 0.01             # TRPO mean-KL bound (reference step_size 0.01)
cg_iters: 10             # conjugate-gradient iterations (rllab default)
hidden_sizes: [100, 100] # Gaussian MLP, ReLU (reference)
init_std: 1.0            # initial std
seed: 0                  # master seed
keep_best: true          # keep the best iteration's parameters
eval_trajs: 20           # rollouts that measure R_expert
eval_seed: 0
lookup: nearest
grid:
  velocity: [0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0, 2.25, 2.5, 2.75, 3.0]
